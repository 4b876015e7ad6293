// Certified Ferrari-Canny bracket of one grasp per thread: the expanding inner polytope of hull.py
// (Zheng's method, EPA-style beneath-beyond insertion), written as one sequential C++ function so that a
// grasp's whole polytope stays in the thread's own memory for the whole run (one fused kernel instead of
// XLA's per-step passes over every lane's facet arrays).
//
// The same source builds two ways (native.py):
//   * CUDA, through NVRTC (CuPy's RawModule): kernel `epa_quality`, one thread per grasp;
//   * the host, through the system C++ compiler: function `epa_quality_host`, OpenMP over grasps.
//
// Compile-time constants (-D): PT_REAL (float or double), PT_EPS, PT_TINY (machine epsilon and least
// normal number of PT_REAL), PT_M (contacts), PT_POOL (points of W kept: 4 per disk for exact cones,
// k per disk for k-edge cones), PT_FACETS, PT_VISIBLE, PT_HORIZON (capacities, as capacity_tiers);
// for CUDA also PT_BLOCK and PT_MIN_BLOCKS (launch bounds) and PT_PERSISTENT (grasps from a counter).
//
// Conventions are those of wrench.py / DESIGN.md: tangent frame s = normalize(n x a), t = n x s with
// a = e_x unless |n_x| >= 0.9 (then e_y); disk W_i = {c_i + A_i f : |f| <= mu}, c_i = (n; p x n / rho),
// A_i = [(s; p x s / rho), (t; p x t / rho)]; cone edges at angles 2 pi j / k.
//
// Outputs per grasp: the certified bracket lower <= d <= upper (lower is 0 unless force closure),
// flags (bit 0 force closure, bit 1 converged, bit 2 overflow: a capacity ran out or the polytope
// became inconsistent, bit 3 float32 could not resolve the grasp: the polytope became inconsistent, a
// force-closure verdict its certificate cannot keep, a polytope rounding broke before the budget ran
// out (finish), or a rank-deficient seed's bound stayed open (deficient_bound); native.py computes
// those again in float64), support queries
// made, facets of the final polytope, most facets visible from one point, most horizon ridges, and the
// work done (facet slots scanned, facets made, new planes measured against their vertices).

#ifdef __CUDACC__
#define PT_FN __device__ __forceinline__
#define PT_METHOD __device__ __forceinline__
#else
#include <cmath>
#include <cstdint>
#define PT_FN static inline __attribute__((always_inline))  // GCC: +0 to 2 % exact, +2 % k = 8
#define PT_METHOD inline __attribute__((always_inline))
using std::fabs;
using std::sqrt;
using std::cos;
using std::sin;
#endif

#ifndef PT_WARP
#define PT_WARP 0  // 1: also the warp driver (CUDA kernel epa_quality_warp; host emulation)
#endif

typedef PT_REAL real;
#define DIM 6
#define MAXV 64  // vertices of the polytope: a facet's vertex set is a 64-bit mask

PT_FN bool is_finite(real x) { return x == x && (x - x) == (real)0; }

PT_FN real dot6(const real* a, const real* b) {
  real acc = a[0] * b[0];
  for (int c = 1; c < DIM; ++c) acc = acc + a[c] * b[c];
  return acc;
}

PT_FN void cross3(const real* a, const real* b, real* out) {
  out[0] = a[1] * b[2] - a[2] * b[1];
  out[1] = a[2] * b[0] - a[0] * b[2];
  out[2] = a[0] * b[1] - a[1] * b[0];
}

// Vertex indices (< 64) of a facet as bits; below, the lowest set bit and the bit count of a mask.
PT_FN unsigned long long vertex_mask(const unsigned char* v) {
  unsigned long long m = 0;
  for (int k = 0; k < 6; ++k) m |= 1ull << v[k];
  return m;
}

#ifdef __CUDACC__
PT_FN int lowest_bit(unsigned long long m) { return __ffsll((long long)m) - 1; }
PT_FN int bit_count(unsigned long long m) { return __popcll(m); }
#else
PT_FN int lowest_bit(unsigned long long m) { return __builtin_ctzll(m); }
PT_FN int bit_count(unsigned long long m) { return __builtin_popcountll(m); }
#endif

PT_FN real inv_sqrt(real x) { return (real)1 / sqrt(x > (real)PT_TINY ? x : (real)PT_TINY); }

// What facet f certifies: every point of it lies at least this far from the origin (for any unit n,
// a facet's points x have |x| >= n.x >= the least n.v over its vertices v).  Two bounds of that
// least value: the offset less the misfit bound (b - e), and the value measured at the 6 vertices less
// its rounding (10 eps scale); the larger counts.  The drivers measure only the facets whose b - e is
// below the nearest facet's certificate.
PT_FN real facet_certificate(const real* n, real b, real e, const real vert[][DIM],
                             const unsigned char* v, real atol) {
  real least = dot6(n, vert[v[0]]);
  for (int c = 1; c < 6; ++c) {
    const real x = dot6(n, vert[v[c]]);
    least = x < least ? x : least;
  }
  least -= atol * (real)(10.0 / 256.0);  // 10 eps scale
  return least > b - e ? least : b - e;
}

// The bracket's allowance for rounding, atol / 16 = 16 eps scale: the inputs' and the disks' rounding
// moves W by a few eps scale, the support points' by a few more, and a unit normal's length is 1 to
// within a few eps (so offsets and support values are off by a few eps scale).  The reported bracket
// is widened by it on both sides (experiments/bracket_rounding.py measures what it covers).
PT_FN real rounding_allowance(real atol) { return atol * (real)0.0625; }

// Unit vector orthogonal to the 5 rows of `rows` (modified Gram-Schmidt, then the column of I - Q^T Q
// with the largest diagonal entry, re-projected once): the formula of hull._facet_normal.
PT_FN void facet_normal(real rows[5][DIM], real* n) {
  real q[5][DIM];
  for (int i = 0; i < 5; ++i) {
    real v[DIM];
    for (int c = 0; c < DIM; ++c) v[c] = rows[i][c];
    for (int j = 0; j < i; ++j) {
      real d = dot6(v, q[j]);
      for (int c = 0; c < DIM; ++c) v[c] = v[c] - d * q[j][c];
    }
    real r = inv_sqrt(dot6(v, v));
    for (int c = 0; c < DIM; ++c) q[i][c] = v[c] * r;
  }
  int best = 0;
  real best_diag = -1;
  for (int c = 0; c < DIM; ++c) {
    real d = 1;
    for (int i = 0; i < 5; ++i) d = d - q[i][c] * q[i][c];
    if (c == 0 || d > best_diag) {
      best_diag = d;
      best = c;
    }
  }
  for (int c = 0; c < DIM; ++c) {
    real acc = (c == best) ? (real)1 : (real)0;
    for (int i = 0; i < 5; ++i) acc = acc - q[i][best] * q[i][c];
    n[c] = acc;
  }
  for (int i = 0; i < 5; ++i) {
    real d = dot6(n, q[i]);
    for (int c = 0; c < DIM; ++c) n[c] = n[c] - d * q[i][c];
  }
  real r = inv_sqrt(dot6(n, n));
  for (int c = 0; c < DIM; ++c) n[c] = n[c] * r;
}

// The largest misfit |n.v - b| of the plane (n, b) at the 5 vertices `others`.
PT_FN real plane_misfit(const real* n, real b, real vert[][DIM], const unsigned char* others) {
  real miss = 0;
  for (int i = 0; i < 5; ++i) {
    real d = fabs(dot6(n, vert[others[i]]) - b);
    miss = d > miss ? d : miss;
  }
  return miss;
}

// Turns the plane (n, b) outward: away from the interior point.
PT_FN void orient_outward(real* n, real* b, const real* interior) {
  if (dot6(n, interior) > *b) {
    for (int c = 0; c < DIM; ++c) n[c] = -n[c];
    *b = -*b;
  }
}

// Finishes a candidate normal n (any length) of the facet through `anchor` and the 5 vertices `others`:
// normalises it, sets the offset b = n.anchor, recomputes n from the vertices (Gram-Schmidt) if the
// plane misses one of them by more than tol, and turns it outward (away from `interior`).  Returns the
// plane's misfit at the vertices as measured (the misfit bound the facet starts with, less rounding).
PT_FN real settle_plane(real* n, real vert[][DIM], const unsigned char* others, const real* anchor,
                        const real* interior, real tol, real* b) {
  real r = inv_sqrt(dot6(n, n));
  for (int c = 0; c < DIM; ++c) n[c] = n[c] * r;
  *b = dot6(n, anchor);
  real miss = plane_misfit(n, *b, vert, others);
  if (!(miss <= tol)) {
    real rows[5][DIM];
    for (int i = 0; i < 5; ++i)
      for (int c = 0; c < DIM; ++c) rows[i][c] = vert[others[i]][c] - anchor[c];
    facet_normal(rows, n);
    *b = dot6(n, anchor);
    miss = plane_misfit(n, *b, vert, others);
  }
  orient_outward(n, b, interior);
  return miss;
}

// The plane through a horizon ridge and s, from the two facets that meet at the ridge: both normals
// are orthogonal to the ridge, so the new normal is dist_f n_g - dist_g n_f (dist: signed distance of s
// to each facet's plane; dist_f > 0 >= dist_g makes it outward, and dist_g may be up to the visibility
// tolerance, so it is oriented afterwards).  Its misfit at the ridge's vertices is
// (dist_f miss_g - dist_g miss_f) / |n| plus rounding: with the parents' misfit bounds ef, eg that
// gives the new facet's bound (returned).  Only when that bound exceeds `bound_tol` is the plane
// measured against the ridge (and recomputed from it if it misses by more than tol: settle_plane).
// `round_tol` is the rounding of one generation, per unit of (|dist_f| + |dist_g|) / |n| and in all.
PT_FN real ridge_plane(const real* nf, real df, real ef, const real* ng, real dg, real eg,
                       real vert[][DIM], const unsigned char* ridge, const real* s,
                       const real* interior, real tol, real bound_tol, real round_tol, real* n,
                       real* b, int* checked) {
  for (int c = 0; c < DIM; ++c) n[c] = df * ng[c] - dg * nf[c];
  real r = inv_sqrt(dot6(n, n));
  real adg = fabs(dg);  // dg <= atol, not always <= 0
  real bound = ((df * eg + adg * ef) + (df + adg) * round_tol) * r + round_tol;
  if (bound <= bound_tol) {
    for (int c = 0; c < DIM; ++c) n[c] = n[c] * r;
    *b = dot6(n, s);
    orient_outward(n, b, interior);  // dg may be positive (up to atol): then n can point inward
    return bound;
  }
  ++*checked;
  return settle_plane(n, vert, ridge, s, interior, tol, b) + round_tol;
}

// Plans the cone from s over the horizon (visible facets have fstate 2; hz_f, hz_c name each horizon
// ridge by its visible facet and the position of the vertex it drops).  For horizon ridge r it fills
// hz_g / hz_cg (the facet across it, and that facet's position of the ridge), hz_v (the ridge's 5
// vertices, ascending), hz_n / hz_b / hz_e (the plane of the new facet through the ridge and s, and
// its misfit bound) and hz_m (for each of the new facet's ridges through s, the horizon ridge of the
// new facet across it); fdist holds every valid facet's signed distance to s (from the visibility
// scan), ferr every facet's misfit bound.  Writes nothing but the visible facets' neighbour entries
// (they are about to go).  False: inconsistent adjacency (the caller stops with the bracket so far).
PT_FN bool cone_horizon(real fn[][DIM], const real* fdist, const real* ferr, unsigned char fv[][6],
                        const unsigned long long* fmask, short nbr[][6], real vert[][DIM],
                        const real* s, const real* interior, real tol, real bound_tol,
                        real round_tol, int n_vis, int n_hz, const short* hz_f,
                        const unsigned char* hz_c, short* hz_g, unsigned char* hz_cg,
                        unsigned char hz_v[][5], real hz_n[][DIM], real* hz_b, real* hz_e,
                        short hz_m[][5], int* checked) {
  for (int r = 0; r < n_hz; ++r) {
    int f = hz_f[r], c = hz_c[r];
    int g = nbr[f][c];
    // g's position of the ridge: that of its one vertex f lacks (fv is ascending).
    unsigned long long extra = fmask[g] & ~fmask[f];
    if (bit_count(extra) != 1) return false;
    int cg = bit_count(fmask[g] & (extra - 1));
    if (nbr[g][cg] != f) return false;
    hz_g[r] = (short)g;
    hz_cg[r] = (unsigned char)cg;
    for (int k = 0; k < 5; ++k) hz_v[r][k] = fv[f][k + (k >= c ? 1 : 0)];
    hz_e[r] = ridge_plane(fn[f], fdist[f], ferr[f], fn[g], fdist[g], ferr[g], vert, hz_v[r], s,
                          interior, tol, bound_tol, round_tol, hz_n[r], &hz_b[r], checked);
  }
  for (int r = 0; r < n_hz; ++r) nbr[hz_f[r]][hz_c[r]] = (short)(-(r + 1));  // mark the crossings
  // The new facet's ridges through s: rotate about the 3-face (the ridge minus its vertex i) through
  // the visible facets until a horizon crossing is met; the new facet there is the neighbour.
#ifdef __CUDACC__
  // One walk after another, the sixth session's order.  With the passes below (and the seventh
  // session's setup) the thread driver ran 0.89x on an H100 (BENCHMARKS.md): where every thread walks
  // its own polytope in local memory, listing the walks is extra memory traffic.
  const int n_passes = 1;
#else
  // In passes: about half of the walks end after their first step (ridge vertex i sits at position i
  // of f, or i + 1 past the dropped position c), and nearly all of the rest after one more, so a walk's
  // exit branch is a coin toss.  The first pass takes the first step of every walk and lists the walks
  // that go on (a branch-free append), the second one more step of those, the third the few left to
  // their end (each pass walks from the start: the same walks).
  const int n_passes = 3;
#endif
  short pending[n_passes == 1 ? 1 : 5 * PT_HORIZON];
  int n_pending = 5 * n_hz;  // one pass: every walk, in order
  if (n_passes > 1) {
    n_pending = 0;
    for (int r = 0; r < n_hz; ++r) {
      const int f = hz_f[r], c = hz_c[r];
      for (int i = 0; i < 5; ++i) {
        const int nx = nbr[f][i + (i >= c ? 1 : 0)];
        hz_m[r][i] = (short)(-nx - 1);
        pending[n_pending] = (short)(5 * r + i);
        n_pending += nx >= 0 ? 1 : 0;
      }
    }
  }
  for (int pass = n_passes == 1 ? 1 : 0; pass < 2; ++pass) {
    int n_left = 0;
    for (int k = 0; k < n_pending; ++k) {
      const int walk = n_passes == 1 ? k : pending[k];
      const int r = walk / 5, i = walk % 5;
      const int f = hz_f[r], c = hz_c[r];
      int nx = nbr[f][i + (i >= c ? 1 : 0)];
      int cur = f, o = fv[f][c];  // f's other vertex off the 3-face
      // The last pass takes its walks to the end.
      for (int step = 0; nx >= 0 && (pass == 1 || step == 0); ++step) {
        unsigned long long extra = fmask[nx] & ~fmask[cur];  // the vertex of nx that cur lacks
        if (extra == 0 || step >= n_vis) return false;
        int e = o;  // leave nx across its ridge that drops cur's other vertex
        o = lowest_bit(extra);
        cur = nx;
        // fv is ascending, so e's position is the number of cur's vertices below e.
        nx = nbr[cur][bit_count(fmask[cur] & ((1ull << e) - 1))];
      }
      hz_m[r][i] = (short)(-nx - 1);
      if (n_passes > 1) {
        pending[n_left] = pending[k];  // n_left <= k
        n_left += nx >= 0 ? 1 : 0;
      }
    }
    n_pending = n_left;
  }
  return true;
}

// The support value of the circular friction cones' unit-normal-force disks along the force direction
// -w (unit): max_i -n_i.w + mu |w - (n_i.w) n_i| over the unit normals cen[i][0..2]; 3e38 if w ~ 0.
PT_FN real cone_force_support(const real cen[][DIM], real mu, const real* w) {
  real ww = w[0] * w[0] + w[1] * w[1] + w[2] * w[2];
  if (!(ww > (real)1e3 * (real)PT_EPS)) return (real)3.0e38;
  real h = -(real)3.0e38;
  for (int i = 0; i < PT_M; ++i) {
    real d = cen[i][0] * w[0] + cen[i][1] * w[1] + cen[i][2] * w[2];
    real perp2 = ww - d * d;
    real hi = -d + mu * sqrt(perp2 > 0 ? perp2 : (real)0);
    h = hi > h ? hi : h;
  }
  return h * inv_sqrt(ww);
}

struct Output {
  real lower, upper;
  int flags, iterations, n_facets, max_visible, max_horizon;
  int scanned, created, checked;  // work done: slots scanned, facets made, planes measured (the floor)
  int thin;  // setup_grasp's rank-deficient seed: the first round within eps_simplex (qb[thin]); else -1
};

PT_FN Output empty_output() {
  Output out;
  out.lower = 0;
  out.upper = 0;
  out.flags = 0;
  out.iterations = 0;
  out.n_facets = 0;
  out.max_visible = 0;
  out.max_horizon = 0;
  out.scanned = 0;
  out.created = 0;
  out.checked = 0;
  out.thin = -1;
  return out;
}

// The lanes that share a grasp's setup: Lanes<1> is one thread doing all of it (the thread driver,
// and the warp driver's host emulation); Lanes<32> the lanes of a CUDA warp.  id() is this lane,
// sync() orders the lanes' shared-memory accesses, argmax(v, i) makes every lane hold the first
// (lowest index) largest value over the lanes (i < 0: none), any(p) whether p holds on some lane, and
// min(v) the least v over the lanes.
template <int N>
struct Lanes;
template <>
struct Lanes<1> {
  static PT_METHOD int id() { return 0; }
  static PT_METHOD void sync() {}
  static PT_METHOD void argmax(real&, int&) {}
  static PT_METHOD bool any(bool p) { return p; }
  static PT_METHOD real min(real v) { return v; }
};
#if defined(__CUDACC__) && PT_WARP
template <>
struct Lanes<32> {
  static PT_METHOD int id() { return (int)(threadIdx.x & 31u); }
  static PT_METHOD void sync() { __syncwarp(); }
  static PT_METHOD void argmax(real& v, int& i) {
    for (int o = 16; o > 0; o >>= 1) {
      real ov = __shfl_xor_sync(0xffffffffu, v, o);
      int oi = __shfl_xor_sync(0xffffffffu, i, o);
      if (oi >= 0 && (i < 0 || ov > v || (ov == v && oi < i))) {
        v = ov;
        i = oi;
      }
    }
    // Lane 0's answer for all (as warp_argmin): a NaN (overflowed input) must not split the lanes.
    v = __shfl_sync(0xffffffffu, v, 0);
    i = __shfl_sync(0xffffffffu, i, 0);
  }
  static PT_METHOD bool any(bool p) { return __any_sync(0xffffffffu, p) != 0; }
  static PT_METHOD real min(real v) {  // exact: the same value whatever the order
    for (int o = 16; o > 0; o >>= 1) {
      real ov = __shfl_xor_sync(0xffffffffu, v, o);
      v = ov < v ? ov : v;
    }
    return __shfl_sync(0xffffffffu, v, 0);
  }
};
#endif

// The first (lowest) index of the largest of v[0..n), the lanes sharing the scan: what the loop
// `arg = 0; for q: arg = v[q] > v[arg] ? q : arg` gives.
template <int LANES>
PT_FN int first_argmax(const real* v, int n) {
  if constexpr (LANES == 1) {
    int arg = 0;
    for (int q = 1; q < n; ++q) arg = v[q] > v[arg] ? q : arg;
    return arg;
  }
  int arg = -1;
  real best = 0;
  for (int q = Lanes<LANES>::id(); q < n; q += LANES)
    if (arg < 0 || v[q] > best) {
      best = v[q];
      arg = q;
    }
  Lanes<LANES>::argmax(best, arg);
  return arg;
}

// The pairs (a, b, b) and triples (a, b, k) of contacts, a < b < k, whose spherical caps the quick exit
// of setup_grasp tries, in the order of the loops over a, b, k.
struct CapList {
  unsigned char a[PT_M * PT_M * PT_M], b[PT_M * PT_M * PT_M], k[PT_M * PT_M * PT_M];
  int n;
};
PT_FN constexpr CapList cap_list() {
  CapList l{};
  for (int a = 0; a < PT_M; ++a)
    for (int b = a + 1; b < PT_M; ++b)
      for (int k = b; k < PT_M; ++k) {
        l.a[l.n] = (unsigned char)a;
        l.b[l.n] = (unsigned char)b;
        l.k[l.n] = (unsigned char)k;
        ++l.n;
      }
  return l;
}
#ifdef __CUDACC__
__device__ constexpr CapList kCaps = cap_list();
#else
constexpr CapList kCaps = cap_list();
#endif

// Whether a rotation about the line through a pair of contacts (kCaps' pairs from `first`, every
// `step`-th) is resisted by no other contact's circular friction cone (setup_grasp's second quick exit).
#ifdef __CUDACC__
PT_FN
#else
static __attribute__((noinline))  // cold: out of line keeps the iteration's code as it was (host)
#endif
bool free_pair_rotation(const real* points, const real cen[][DIM], const real ax0[][DIM],
                        const real ax1[][DIM], real mu, int first, int step) {
  const real eps = (real)PT_EPS;
  bool twist = false;
  for (int t = first; t < kCaps.n; t += step) {
    const int a = kCaps.a[t], b = kCaps.b[t];
    if (kCaps.k[t] != b) continue;
    const real* pa = points + 3 * a;
    const real* pb = points + 3 * b;
    real om[3], pa2 = 0, pb2 = 0, om2 = 0;
    for (int c = 0; c < 3; ++c) {
      om[c] = pb[c] - pa[c];
      pa2 = pa2 + pa[c] * pa[c];
      pb2 = pb2 + pb[c] * pb[c];
      om2 = om2 + om[c] * om[c];
    }
    bool plus = true, minus = true;  // the rotation +omega, -omega: no other contact resists
    for (int o = 0; o < PT_M; ++o) {
      if (o == a || o == b) continue;
      real r[3], v[3];
      for (int c = 0; c < 3; ++c) r[c] = points[3 * o + c] - pa[c];
      cross3(om, r, v);
      const real vn = v[0] * cen[o][0] + v[1] * cen[o][1] + v[2] * cen[o][2];
      const real vs = v[0] * ax0[o][0] + v[1] * ax0[o][1] + v[2] * ax0[o][2];
      const real vt = v[0] * ax1[o][0] + v[1] * ax1[o][1] + v[2] * ax1[o][2];
      const real slide = mu * sqrt(vs * vs + vt * vt);
      plus = plus && vn + slide <= 0;
      minus = minus && slide - vn <= 0;
    }
    // Coincident contacts define no line (the bound keeps omega well above rounding).
    twist = twist || ((plus || minus) && om2 > (real)1e6 * eps * eps * (pa2 + pb2));
  }
  return twist;
}

// What a grasp's iteration needs, computed once (by both drivers): the wrench disks (centre, axes),
// the pool of disk-boundary points, the tolerances, the seed simplex (its 7 vertices; facet j lacks
// vertex j) with its planes and misfit bounds, and the interior point; and the setup's own work
// arrays (the greedy Gram-Schmidt over the pool), so that the warp driver holds all of it once, in
// shared memory.
struct Setup {
  real cen[PT_M][DIM], ax0[PT_M][DIM], ax1[PT_M][DIM];
  real pool[DIM][PT_POOL];  // one row per coordinate, so that the loops over points vectorise
  real mu;
  real atol, plane_tol, bound_tol, round_tol;
  real vert[7][DIM];
  real seed_n[7][DIM], seed_b[7], seed_e[7];
  real interior[DIM];
  real d2[PT_POOL], resid[DIM][PT_POOL], proj[DIM][PT_POOL];  // work arrays of the seed simplex
  real qb[DIM][DIM], rmat[DIM][DIM], rinv[DIM][DIM];
};

// The 6 vertices (ascending) of seed facet j: all of 0..6 but j.
PT_FN void seed_facet_vertices(int j, unsigned char* v) {
  int col = 0;
  for (int k = 0; k < 7; ++k)
    if (k != j) v[col++] = (unsigned char)k;
}

// Validation, wrench disks, the quick exit and the seed simplex of one grasp.  False when `out` already
// holds the grasp's answer (invalid input, cones in a half-space, rank-deficient); true when the
// iteration must run from `g`.  LANES lanes share the loops over pool points and seed facets (g in
// their shared memory); the rest every lane computes itself, so that all take the same branches.  Each
// element is computed by the same operations in the same order whatever LANES is: the same bits.
template <int LANES>
PT_FN bool setup_grasp(const real* points, const real* normals, real mu, real rho, const real* edge_cs,
                       Setup& g, Output& out) {
  typedef Lanes<LANES> L;
  const int lane = L::id();
  const real eps = (real)PT_EPS;
  out = empty_output();
  g.mu = mu;

  // --- validation (invalid grasps: quality 0, not force closure, not converged) ---
  bool bad = !(is_finite(mu) && mu >= 0 && is_finite(rho) && rho > 0);
  for (int i = 0; i < 3 * PT_M; ++i) bad = bad || !is_finite(points[i]) || !is_finite(normals[i]);
  if (bad) return false;

  // --- wrench disks (one a lane) ---
  bool zero_normal = false;
  const real inv_rho = (real)1 / rho;
  for (int i = lane; i < PT_M; i += LANES) {
    const real* p = points + 3 * i;
    real n[3] = {normals[3 * i], normals[3 * i + 1], normals[3 * i + 2]};
    real nrm = sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
    // Zero is what the host check calls zero (|n|^2 < 1e-18, quality._ZERO_NORMAL_SQ): a short normal
    // (1e-5, an unnormalised cross product of a small triangle in metres) is normalised like any other.
    zero_normal = zero_normal || !(nrm > (real)1e-10);
    // Divided, not multiplied by 1 / nrm: the correctly rounded n decides the tangent frame's
    // |n_x| >= 0.9 test of DESIGN.md as a float64 computation would, but within a rounding of 0.9.
    for (int c = 0; c < 3; ++c) n[c] = n[c] / nrm;
    real a[3] = {0, 0, 0};
    a[fabs(n[0]) >= (real)0.9 ? 1 : 0] = 1;
    real s[3], t[3], pn[3], ps[3], pt[3];
    cross3(n, a, s);
    real sn = sqrt(s[0] * s[0] + s[1] * s[1] + s[2] * s[2]);
    const real inv_sn = (real)1 / (sn > (real)PT_TINY ? sn : (real)PT_TINY);
    for (int c = 0; c < 3; ++c) s[c] = s[c] * inv_sn;
    cross3(n, s, t);
    cross3(p, n, pn);
    cross3(p, s, ps);
    cross3(p, t, pt);
    for (int c = 0; c < 3; ++c) {
      g.cen[i][c] = n[c];
      g.cen[i][c + 3] = pn[c] * inv_rho;
      g.ax0[i][c] = s[c];
      g.ax0[i][c + 3] = ps[c] * inv_rho;
      g.ax1[i][c] = t[c];
      g.ax1[i][c + 3] = pt[c] * inv_rho;
    }
  }
  if (L::any(zero_normal)) return false;
  L::sync();  // the disks
  const real (*cen)[DIM] = g.cen;
  // --- quick exit: every cone's forces in one open half-space ---
  // If the friction cones' forces all lie in an open half-space {f : v.f < 0}, the wrench direction
  // (v, 0) has support value h <= 0 on W: nothing balances a force along -v, so the grasp is not force
  // closure (what the iteration would conclude, later).  For circular cones that happens exactly when
  // the unit normals fit in a spherical cap of angular radius below 90 deg - atan(mu); the least cap
  // around m points is centred on a pair's midpoint or on a triple's circumcentre, so v is minus each
  // of those.  The circular cone's support value bounds that of the k-edge cone inscribed in it.
  // The lanes share the pairs and triples (kCaps; the least value is exact, whatever the order).
  {
    real best = (real)3.0e38;
    for (int t = lane; t < kCaps.n; t += LANES) {
      const int a = kCaps.a[t], b = kCaps.b[t], k = kCaps.k[t];
      real w[3];
      if (k == b) {
        for (int c = 0; c < 3; ++c) w[c] = cen[a][c] + cen[b][c];
      } else {
        real e1[3], e2[3];
        for (int c = 0; c < 3; ++c) {
          e1[c] = cen[b][c] - cen[a][c];
          e2[c] = cen[k][c] - cen[a][c];
        }
        cross3(e1, e2, w);
        if (w[0] * cen[a][0] + w[1] * cen[a][1] + w[2] * cen[a][2] < 0)
          for (int c = 0; c < 3; ++c) w[c] = -w[c];
      }
      real h = cone_force_support(cen, mu, w);
      best = h < best ? h : best;
    }
    best = L::min(best);
    if (best <= 0) {
      out.upper = best;
      out.flags = 2;  // converged, not force closure
      return false;
    }
  }
  // --- quick exit: a rotation about the line through two contacts that no other cone resists ---
  // Rotating the object about the line through contacts a and b (angular velocity +-omega, omega =
  // p_b - p_a) moves contact o with velocity v_o = omega x (p_o - p_a), and contacts a, b not at all.
  // That twist is the wrench direction u = (-omega x p_a, rho omega): u.w = v_o.f for a force f at
  // contact o (its wrench (f, p_o x f / rho)), so the support value of W along u is
  // max(0, max over the other contacts of v_o.n_o + mu |v_o - (v_o.n_o) n_o|).  If every other
  // contact's is <= 0, h(u) = 0: not force closure (a contact pair is never force closure, m = 2).
  // As for the half-space exit, the circular cone's value bounds that of the inscribed k-edge cone.
  // The lanes share the pairs (kCaps' entries with k == b).
  {
    const bool twist = free_pair_rotation(points, cen, g.ax0, g.ax1, mu, lane, LANES);
    if (L::any(twist)) {
      out.upper = 0;
      out.flags = 2;  // converged, not force closure
      return false;
    }
  }
  // Points of W on the disk boundaries (edge points for cone = k; 4 per disk seed the exact case);
  // edge_cs holds cos, sin of the angles.
  const int per_disk = PT_POOL / PT_M;
  real (*pool)[PT_POOL] = g.pool;
  auto pool_point = [&](int i, int c, int j) {
    pool[c][i * per_disk + j] =
        g.cen[i][c] + mu * (g.ax0[i][c] * edge_cs[2 * j] + g.ax1[i][c] * edge_cs[2 * j + 1]);
  };
  if constexpr (LANES == 1) {  // a disk's points one after another (they vectorise)
    for (int i = 0; i < PT_M; ++i)
      for (int c = 0; c < DIM; ++c)
        for (int j = 0; j < per_disk; ++j) pool_point(i, c, j);
  } else {
    for (int q = lane; q < PT_POOL; q += LANES)
      for (int c = 0; c < DIM; ++c) pool_point(q / per_disk, c, q % per_disk);
  }
  // The largest wrench norm over the disks, bounded by |centre| + mu times the largest singular value
  // of the disk's two axes: the tolerances below follow the coordinates the iteration computes with
  // (where torques dwarf forces, the axes can be far longer than the centres).
  real scale = 0;
  for (int i = 0; i < PT_M; ++i) {
    const real aa = dot6(g.ax0[i], g.ax0[i]), bb = dot6(g.ax1[i], g.ax1[i]), ab = dot6(g.ax0[i], g.ax1[i]);
    const real half = (real)0.5 * (aa - bb);
    const real sigma = sqrt((real)0.5 * (aa + bb) + sqrt(half * half + ab * ab));
    const real r = sqrt(dot6(cen[i], cen[i])) + mu * sigma;
    scale = r > scale ? r : scale;
  }
  const real atol = (real)256 * eps * scale;
  g.atol = atol;
  const real eps_simplex = (real)1e3 * eps * scale;
  // Planes are measured against their vertices, and recomputed from them if they miss by more than
  // plane_tol; a new facet's plane is measured only when its misfit bound exceeds bound_tol (both well
  // inside the visibility tolerance atol).  round_tol: one generation's rounding (see ridge_plane).
  const real plane_tol = (real)0.25 * atol;
  const real round_tol = (real)12 * eps * scale;
  g.plane_tol = plane_tol;
  g.bound_tol = (real)0.5 * atol;
  g.round_tol = round_tol;
  L::sync();  // the pool

  // --- initial simplex: 7 points of the pool, each farthest from the affine hull of those before ---
  real (*vert)[DIM] = g.vert;
  real (*qb)[DIM] = g.qb;
  real (*rmat)[DIM] = g.rmat;
  {
    // One thread keeps the work arrays in its own frame (they cannot alias g: the loops vectorise).
    constexpr int OWN = LANES == 1 ? PT_POOL : 1;
    real d2_own[OWN], resid_own[DIM][OWN], proj_own[DIM][OWN];
    real* d2 = LANES == 1 ? d2_own : g.d2;
    real (*resid)[PT_POOL] = LANES == 1 ? (real (*)[PT_POOL])resid_own : g.resid;
    real (*proj)[PT_POOL] = LANES == 1 ? (real (*)[PT_POOL])proj_own : g.proj;
    for (int q = lane; q < PT_POOL; q += LANES) d2[q] = 0;
    for (int c = 0; c < DIM; ++c) {
      real mean = 0;
      for (int q = 0; q < PT_POOL; ++q) mean = mean + pool[c][q];
      mean = mean * ((real)1 / (real)PT_POOL);
      for (int q = lane; q < PT_POOL; q += LANES)
        d2[q] = d2[q] + (pool[c][q] - mean) * (pool[c][q] - mean);
    }
    L::sync();
    const int first = first_argmax<LANES>(d2, PT_POOL);
    L::sync();  // every lane has read d2
    // Greedy Gram-Schmidt: q[a] is the unit residual of the point chosen in round a; R[a][b] the
    // component of (vertex b+1 - vertex 0) along q[a], so that the edge matrix is Q R (R upper
    // triangular).  Squared residual lengths are updated, not recomputed (the chosen one's is exact).
    // Where W is thin (torques a thousandth of the forces) the update cancels, and the greedy choice
    // may take a point of small residual and find the seed rank-deficient: deficient_bound then gives
    // an honest bracket, and in float32 the float64 redo computes the grasp (recomputing the lengths
    // every round instead cost 2 % of the kernel's time, experiments/ab_host_kernel.py).
    for (int q = lane; q < PT_POOL; q += LANES) d2[q] = 0;
    for (int c = 0; c < DIM; ++c)
      for (int q = lane; q < PT_POOL; q += LANES) {
        resid[c][q] = pool[c][q] - pool[c][first];
        d2[q] = d2[q] + resid[c][q] * resid[c][q];
      }
    for (int c = lane; c < DIM; c += LANES) vert[0][c] = pool[c][first];
    bool independent = true;
    for (int a = 0; a < DIM; ++a) {
      L::sync();  // resid, d2, proj as the lanes left them
      const int arg = first_argmax<LANES>(d2, PT_POOL);
      real d2max = 0;
      for (int c = 0; c < DIM; ++c) d2max = d2max + resid[c][arg] * resid[c][arg];
      if (independent && !(d2max > eps_simplex * eps_simplex)) out.thin = a;  // every lane: the same
      independent = independent && d2max > eps_simplex * eps_simplex;
      const real rn = inv_sqrt(d2max);
      real qa[DIM];
      for (int c = 0; c < DIM; ++c) qa[c] = resid[c][arg] * rn;
      real rcol[DIM];
      for (int b = 0; b < a; ++b) rcol[b] = proj[b][arg];
      L::sync();  // every lane has read resid[.][arg] and proj[.][arg]
      for (int c = lane; c < DIM; c += LANES) {
        vert[a + 1][c] = pool[c][arg];
        qb[a][c] = qa[c];
      }
      if (lane == 0) {
        for (int b = 0; b < a; ++b) rmat[b][a] = rcol[b];
        rmat[a][a] = sqrt(d2max);
      }
      for (int q = lane; q < PT_POOL; q += LANES) proj[a][q] = 0;
      for (int c = 0; c < DIM; ++c)
        for (int q = lane; q < PT_POOL; q += LANES) proj[a][q] = proj[a][q] + resid[c][q] * qa[c];
      for (int c = 0; c < DIM; ++c)
        for (int q = lane; q < PT_POOL; q += LANES) resid[c][q] = resid[c][q] - proj[a][q] * qa[c];
      for (int q = lane; q < PT_POOL; q += LANES) {
        real left = d2[q] - proj[a][q] * proj[a][q];
        d2[q] = left > 0 ? left : (real)0;
      }
    }
    if (!independent) {  // rank-deficient seed: no polytope; the drivers bound d (deficient_bound)
      L::sync();           // qb as the lanes left it (every lane takes this branch)
      out.flags = 0;
      return false;
    }
  }
  L::sync();  // vert, qb, rmat
  real* interior = g.interior;
  real centroid[DIM];
  for (int c = 0; c < DIM; ++c) {
    real acc = 0;
    for (int r = 0; r < 7; ++r) acc = acc + vert[r][c];
    centroid[c] = acc * ((real)1 / (real)7);
  }
  for (int c = lane; c < DIM; c += LANES) interior[c] = centroid[c];

  // Facet j lacks vertex j.  With the edge matrix E = Q R, row j-1 of E^-1 = R^-1 Q^T is orthogonal to
  // every edge but edge j: the normal of facet j (j >= 1); their sum is the normal of facet 0.
  real (*rinv)[DIM] = g.rinv;
  if (lane == 0)
    for (int i = DIM - 1; i >= 0; --i) {
      for (int j = 0; j < DIM; ++j) rinv[i][j] = 0;
      rinv[i][i] = (real)1 / rmat[i][i];
      for (int j = i + 1; j < DIM; ++j) {
        real acc = 0;
        for (int k = i; k < j; ++k) acc = acc + rinv[i][k] * rmat[k][j];
        rinv[i][j] = -acc / rmat[j][j];
      }
    }
  L::sync();  // rinv, interior
  for (int jc = lane; jc < 6 * DIM; jc += LANES) {
    const int j = jc / DIM + 1, c = jc - (j - 1) * DIM;
    real acc = 0;
    for (int k = j - 1; k < DIM; ++k) acc = acc + rinv[j - 1][k] * qb[k][c];
    g.seed_n[j][c] = acc;
  }
  L::sync();  // seed_n[1..6]
  for (int c = lane; c < DIM; c += LANES) {
    real dual_sum = 0;
    for (int j = 1; j < 7; ++j) dual_sum = dual_sum + g.seed_n[j][c];
    g.seed_n[0][c] = dual_sum;
  }
  L::sync();  // seed_n[0]
  for (int j = lane; j < 7; j += LANES) {
    // An ill-conditioned simplex gets its normal from the vertices instead.
    unsigned char v[6];
    seed_facet_vertices(j, v);
    g.seed_e[j] =
        settle_plane(g.seed_n[j], vert, v, vert[v[5]], interior, plane_tol, &g.seed_b[j]) + round_tol;
  }
  L::sync();  // the seed planes
  return true;
}

// The support value of W along the unit vector u, and the support point s: the closed form of the
// circular disks (exact cones), or the best pool point (k-edge cones).
PT_FN real support(const Setup& g, const real* u, bool exact, real* s) {
  const real mu = g.mu;
  if (exact) {
    int arg = 0;
    real hbest = 0, a0best = 0, a1best = 0, nbest = 0;
    for (int i = 0; i < PT_M; ++i) {
      real a0 = dot6(g.ax0[i], u), a1 = dot6(g.ax1[i], u);
      real an = sqrt(a0 * a0 + a1 * a1);
      real hi = dot6(g.cen[i], u) + mu * an;
      if (i == 0 || hi > hbest) {
        hbest = hi;
        arg = i;
        a0best = a0;
        a1best = a1;
        nbest = an;
      }
    }
    real dn = nbest > (real)PT_TINY ? nbest : (real)PT_TINY;
    real d0 = a0best / dn, d1 = a1best / dn;
    for (int c = 0; c < DIM; ++c)
      s[c] = g.cen[arg][c] + mu * (g.ax0[arg][c] * d0 + g.ax1[arg][c] * d1);
    return hbest;
  }
  real hq[PT_POOL];
  for (int q = 0; q < PT_POOL; ++q) hq[q] = g.pool[0][q] * u[0];
  for (int c = 1; c < DIM; ++c)
    for (int q = 0; q < PT_POOL; ++q) hq[q] = hq[q] + g.pool[c][q] * u[c];
  const int arg = first_argmax<1>(hq, PT_POOL);
  for (int c = 0; c < DIM; ++c) s[c] = g.pool[c][arg];
  return hq[arg];
}

// The outcome of a grasp whose seed simplex came out rank-deficient (setup_grasp: out.thin >= 0): no
// polytope, so lower = 0, and the lesser support value of u = +-qb[thin] (the unit residual across
// which the pool is thinnest; W's width across it is the sum of the two) bounds d = min_{|u|=1} h(u)
// from above (3e38 where qb[thin] is zero: an exactly flat pool).  The bracket is closed (converged; not
// force closure) where that bound is <= 0 or within the floor.  Otherwise the dtype could not tell a
// thin W (torques small against forces) from a flat one: in float32 flag bit 3, so that native.py
// computes the grasp again in float64 (hull.deficient_upper, the XLA twin, leaves it open).  Each lane
// computes the same (the warp driver's lanes share g).
#ifdef __CUDACC__
PT_FN
#else
static __attribute__((noinline))  // cold: out of line keeps the iteration's code as it was (host)
#endif
void deficient_bound(const Setup& g, bool exact, real tol, Output& out) {
  const real* thin = g.qb[out.thin];
  real best = (real)3e38, u[DIM], s[DIM];
  if (dot6(thin, thin) > (real)0.5) {
    for (int c = 0; c < DIM; ++c) u[c] = -thin[c];
    const real up = support(g, thin, exact, s), down = support(g, u, exact, s);
    best = up < down ? up : down;
  }
  out.upper = best > 0 && best < (real)3.0e38 ? best + rounding_allowance(g.atol) : best;
  const bool closed = best <= 0 || best <= tol * best + g.atol;
  out.flags = closed ? 2 : (sizeof(real) == 4 ? 8 : 0);
}

// One support query along u, the unit normal of the nearest facet (offset bmin), and the bracket after
// it: the support value bounds d from above, bmin from below; s is the support point.  True: stop (gap
// within tolerance, certified outside, or, for sign_only, certified inside).
PT_FN bool query(const Setup& g, const real* u, real bmin, bool exact, real tol, int sign_only,
                 real& lower, real& upper, real* s) {
  const real h = support(g, u, exact, s);
  const real atol = g.atol;
  upper = h < upper ? h : upper;
  lower = bmin > lower ? bmin : lower;
  real lo0 = lower > 0 ? lower : (real)0;
  real up0 = upper > 0 ? upper : (real)0;
  return (upper - lo0 <= tol * up0 + atol) || (upper <= 0) || (sign_only && lower > atol);
}

// The largest misfit bound of the seed simplex's facets: where both drivers' running maximum starts.
PT_FN real seed_misfit_max(const Setup& g) {
  real e = 0;
  for (int j = 0; j < 7; ++j) e = g.seed_e[j] > e ? g.seed_e[j] : e;
  return e;
}

// The final bracket and flags.  The loop's bracket (lower: the nearest facets' offsets, upper: the
// least support value) decides the verdict and the stop; the reported one is certified:
//  - lower: b_cert, the least over the final polytope's facets of facet_certificate (the polytope's
//    boundary surrounds the origin, so every ray from it meets a facet at a distance of at least what
//    that facet certifies, and that ray's distance to the boundary of W is no less), less the rounding
//    allowance;
//  - upper: the least support value plus the allowance (an upper <= 0 certifies "not force closure"
//    to the floor and stays as it is).
// A grasp counts as converged when the loop stopped with its bracket closed and the certified one is
// within tol * upper + 2 atol (the misfit bounds, at most about atol / 2, and the allowances add at
// most about 0.7 atol to the loop's gap).  A force-closure verdict the certified lower bound cannot
// keep (a facet whose plane misses its vertices: rounding broke the polytope) is withdrawn, unconverged.
// The last query may have been followed by an insertion: the final polytope (b_near, b_cert) counts.
// The polytopes before it were inside W too, and each certified its least offset less the largest
// misfit bound of any facet made so far: b_hist, the most of that over the polytopes, counts as well
// (in float32 a late insertion can break the polytope, which then certifies less than it did).
PT_FN void finish(real b_near, real b_cert, real b_hist, real lower, real upper, real atol, real tol,
                  bool converged, bool overflow, bool inconsistent, int iterations, int n_valid,
                  Output& out) {
  const real allow = rounding_allowance(atol);
  real lower_raw = b_near > lower ? b_near : lower;
  // Rounding broke the final polytope: its certificate falls more than atol short of the loop's lower
  // bound (a facet far off its plane, or a least offset that fell).
  const bool broken = lower_raw - b_cert > atol;
  b_cert = b_hist > b_cert ? b_hist : b_cert;
  const real lower_cert = b_cert - allow;
  const bool fc_loop = lower_raw > atol && upper > 0;
  const bool fc = fc_loop && lower_cert > 0;
  out.lower = fc ? lower_cert : (real)0;
  out.upper = upper > 0 && upper < (real)3.0e38 ? upper + allow : upper;
  if (fc_loop) converged = converged && fc && out.upper - out.lower <= tol * out.upper + 2 * atol;
  // In float32 such grasps are computed again in float64 (flag bit 3), and so are the unconverged ones
  // whose polytope rounding broke before the iteration budget ran out.  One that stopped on a capacity
  // is left to the overflow redo (float64 with larger capacities, redo_overflowed): nearly all broken
  // polytopes are such, large ones on a capacity of the largest tier (BENCHMARKS.md, twenty-third session);
  // float64 at the same capacities closed 57 % (m = 3) to 86 % (m = 5) of them, the overflow redo's
  // larger ones nearly all.
  const bool redo_broken = !converged && broken && !overflow;
  inconsistent = inconsistent || (fc_loop && (!fc || redo_broken));
  out.flags = (fc ? 1 : 0) | (converged ? 2 : 0) | (overflow ? 4 : 0) | (inconsistent ? 8 : 0);
  out.iterations = iterations;
  out.n_facets = n_valid;
}

// The thread driver: one grasp per thread (the host build, and CUDA's "thread" launch).  The polytope
// lives in the thread's own arrays.
PT_FN Output solve(const real* points, const real* normals, real mu, real rho, const real* edge_cs,
                   real tol, int max_iter, int sign_only, int k_edges) {
  const bool exact = k_edges == 0;
  Output out;
  Setup g;
  if (!setup_grasp<1>(points, normals, mu, rho, edge_cs, g, out)) {
    if (out.thin >= 0) deficient_bound(g, exact, tol, out);
    return out;
  }
  const real atol = g.atol, plane_tol = g.plane_tol, bound_tol = g.bound_tol, round_tol = g.round_tol;
  const real* interior = g.interior;
  real vert[MAXV][DIM];
  for (int r = 0; r < 7; ++r)
    for (int c = 0; c < DIM; ++c) vert[r][c] = g.vert[r][c];

  // --- facets: unit outward normal, offset (n.x = b on the facet), sorted vertex indices, state ---
  real fn[PT_FACETS][DIM];
  real fb[PT_FACETS];
  unsigned char fv[PT_FACETS][6];
  unsigned char fstate[PT_FACETS];  // 0 free, 1 valid, 2 visible from the point being inserted
  short nbr[PT_FACETS][6];          // the facet across the ridge that drops vertex position c
  unsigned long long fmask[PT_FACETS];  // the facet's vertices as bits
  real fdist[PT_FACETS];                // signed distance of the point being inserted to each plane
  real ferr[PT_FACETS];  // bound on the plane's misfit |n.v - b| at the facet's vertices (rounding)
  short free_slot[PT_FACETS];  // slots below hw of deleted facets not yet reused, ascending
  int n_free = 0;
  int hw = 7;                       // slots at and above hw have never been used
  int n_valid = 7;
  for (int j = 0; j < 7; ++j) {
    seed_facet_vertices(j, fv[j]);
    for (int c = 0; c < DIM; ++c) fn[j][c] = g.seed_n[j][c];
    fb[j] = g.seed_b[j];
    ferr[j] = g.seed_e[j];
    fstate[j] = 1;
    // Across facet j's ridge without vertex v lies facet v.
    for (int c = 0; c < 6; ++c) nbr[j][c] = (short)fv[j][c];
    fmask[j] = vertex_mask(fv[j]);
  }
  int nv = 7;
  int jmin = 0;  // the nearest facet (least offset; the lowest slot among equals)
  for (int j = 1; j < 7; ++j) jmin = fb[j] < fb[jmin] ? j : jmin;
  real emax = seed_misfit_max(g);  // the largest misfit bound of any facet made so far
  real b_hist = fb[jmin] - emax;  // the most any polytope so far certified (finish)
  real lower = fb[jmin];
  real upper = (real)3.0e38;
  bool converged = false, overflow = false, inconsistent = false;
  int iterations = 0;

  int vis[PT_VISIBLE + 1];
  // Per horizon ridge: its visible facet and the position of the vertex it drops, the facet across it
  // and that facet's position of the ridge, the ridge's vertices, the new facet's plane, the horizon
  // ridges of its 5 neighbours among the new facets, and its slot.
  short hz_f[PT_HORIZON + 1], hz_g[PT_HORIZON], hz_m[PT_HORIZON][5], hz_slot[PT_HORIZON];
  unsigned char hz_c[PT_HORIZON + 1], hz_cg[PT_HORIZON], hz_v[PT_HORIZON][5];
  real hz_n[PT_HORIZON][DIM], hz_b[PT_HORIZON], hz_e[PT_HORIZON];

  while (iterations < max_iter) {
    real s[DIM];
    if (query(g, fn[jmin], fb[jmin], exact, tol, sign_only, lower, upper, s)) {
      converged = true;
      ++iterations;
      break;
    }

    // Beneath-beyond insertion of s: visible facets go, horizon ridges are coned to s.
    // The same pass finds the nearest facet among those that stay (the new ones are compared below).
    out.scanned += hw;
    int n_vis = 0, jnext = -1;
    real bnext = (real)3.0e38;
    for (int f = 0; f < hw; ++f) {  // branch-free: free slots (below hw, all written once) are masked
      const bool valid = fstate[f] != 0;
      real d = dot6(fn[f], s) - fb[f];
      fdist[f] = d;
      const bool visible = valid && d > atol;
      vis[n_vis < PT_VISIBLE ? n_vis : PT_VISIBLE] = f;  // one spare entry
      n_vis += visible ? 1 : 0;
      const bool nearer = valid && !visible && (jnext < 0 || fb[f] < bnext);
      jnext = nearer ? f : jnext;
      bnext = nearer ? fb[f] : bnext;
    }
    out.max_visible = n_vis > out.max_visible ? n_vis : out.max_visible;
    if (!(n_vis > 0 && n_vis <= PT_VISIBLE && nv < MAXV)) {  // a capacity ran out: stop, bracket kept
      overflow = true;
      break;
    }
    for (int v = 0; v < n_vis; ++v) fstate[vis[v]] = 2;
    // Horizon ridges: a visible facet's ridge whose neighbour across it is not visible.
    int n_hz = 0;
    for (int v = 0; v < n_vis; ++v)
      for (int c = 0; c < 6; ++c) {
        int g = nbr[vis[v]][c];
        const int at = n_hz < PT_HORIZON ? n_hz : PT_HORIZON;  // branch-free append (one spare entry)
        hz_f[at] = (short)vis[v];
        hz_c[at] = (unsigned char)c;
        n_hz += fstate[g] != 2 ? 1 : 0;
      }
    out.max_horizon = n_hz > out.max_horizon ? n_hz : out.max_horizon;
    bool fits = n_hz <= PT_HORIZON && n_hz <= PT_FACETS - n_valid + n_vis && n_hz >= 6;
    if (fits) {
      fits = cone_horizon(fn, fdist, ferr, fv, fmask, nbr, vert, s, interior, plane_tol, bound_tol,
                          round_tol, n_vis, n_hz, hz_f, hz_c, hz_g, hz_cg, hz_v, hz_n, hz_b, hz_e,
                          hz_m, &out.checked);
      inconsistent = !fits;
    }
    if (!fits) {
      for (int v = 0; v < n_vis; ++v) fstate[vis[v]] = 1;
      overflow = true;
      break;
    }
    // Write the new facets into the lowest free slots (visible slots first become free): merge the
    // visible slots (ascending) into the free list, take from its front, then from hw up.
    for (int v = 0; v < n_vis; ++v) fstate[vis[v]] = 0;
    {
      int a = 0, v = 0, k = 0;
      int take = n_hz < n_free + n_vis ? n_hz : n_free + n_vis;
      while (k < take) {  // the `take` lowest of free_slot and vis
        bool from_free = v >= n_vis || (a < n_free && free_slot[a] < vis[v]);
        hz_slot[k++] = from_free ? free_slot[a++] : (short)vis[v++];
      }
      // What is not taken stays free, ascending: the free slots left move to the front, then the
      // visible ones left merge in from the back (in place: the write position never passes the read).
      int nf = n_free - a;
      for (int i = 0; i < nf; ++i) free_slot[i] = free_slot[a + i];
      int left = nf + (n_vis - v);
      for (int w = left - 1, rf = nf - 1, rv = n_vis - 1; w >= 0; --w) {
        bool from_free = rv < v || (rf >= 0 && free_slot[rf] > vis[rv]);
        free_slot[w] = from_free ? free_slot[rf--] : (short)vis[rv--];
      }
      n_free = left;
      for (int r = take; r < n_hz; ++r) hz_slot[r] = (short)hw++;
      for (int r = 0; r < n_hz; ++r) fstate[hz_slot[r]] = 1;
    }
    for (int r = 0; r < n_hz; ++r) {
      int t = hz_slot[r];
      for (int i = 0; i < 5; ++i) fv[t][i] = hz_v[r][i];
      fv[t][5] = (unsigned char)nv;
      fmask[t] = vertex_mask(fv[t]);
      for (int c = 0; c < DIM; ++c) fn[t][c] = hz_n[r][c];
      fb[t] = hz_b[r];
      ferr[t] = hz_e[r];
      emax = hz_e[r] > emax ? hz_e[r] : emax;
      if (jnext < 0 || fb[t] < fb[jnext] || (fb[t] == fb[jnext] && t < jnext)) jnext = t;
      for (int i = 0; i < 5; ++i) nbr[t][i] = hz_slot[hz_m[r][i]];
      nbr[t][5] = hz_g[r];
      nbr[hz_g[r]][hz_cg[r]] = (short)t;
    }
    n_valid += n_hz - n_vis;
    jmin = jnext;
    b_hist = fb[jmin] - emax > b_hist ? fb[jmin] - emax : b_hist;
    out.created += n_hz;
    for (int c = 0; c < DIM; ++c) vert[nv][c] = s[c];
    ++nv;
    ++iterations;
  }

  // jmin is the final polytope's nearest facet, n_valid its facet count (kept up to date).
  real b_cert = facet_certificate(fn[jmin], fb[jmin], ferr[jmin], vert, fv[jmin], g.atol);
  for (int f = 0; f < hw; ++f)
    if (fstate[f] != 0 && fb[f] - ferr[f] < b_cert) {
      const real c = facet_certificate(fn[f], fb[f], ferr[f], vert, fv[f], g.atol);
      b_cert = c < b_cert ? c : b_cert;
    }
  finish(fb[jmin], b_cert, b_hist, lower, upper, atol, tol, converged, overflow, inconsistent,
         iterations, n_valid, out);
  return out;
}

PT_FN void store(long long b, const Output& o, real* lower, real* upper, int* ints) {
  lower[b] = o.lower;
  upper[b] = o.upper;
  int* row = ints + 8 * b;
  row[0] = o.flags;
  row[1] = o.iterations;
  row[2] = o.n_facets;
  row[3] = o.max_visible;
  row[4] = o.max_horizon;
  row[5] = o.scanned;
  row[6] = o.created;
  row[7] = o.checked;
}

#if PT_WARP
// ---------------------------------------------------------------------------------------------------
// The warp driver: one grasp per warp of 32 threads (CUDA's "warp" launch).  The polytope lives in a
// per-warp scratch area of global memory, one row per coordinate (slot-contiguous), so that the scans
// over facet slots are coalesced; the lanes share each insertion's loops over facet slots, visible
// facets, horizon ridges and rotation walks, and execute the rest (setup, support query, stopping
// rule) redundantly, so that every lane holds the same scalars and takes the same branches.  Between
// the loops, __syncwarp orders the lanes' memory accesses; within one loop no iteration reads what
// another writes.  The arithmetic and the order of every choice (visible facets, horizon ridges,
// slots, the nearest facet: the least offset, then the lowest slot) are those of `solve`, so both
// drivers compute the same polytope.
//
// Built for the host with PT_LANES = 1 (epa_quality_warp_host), the same code runs its loops in
// order: the tests compare that emulation with the thread driver.
#ifdef __CUDACC__
#define PT_LANES 32
PT_FN int lane_id() { return (int)(threadIdx.x & 31u); }
PT_FN void warp_sync() { __syncwarp(); }
PT_FN unsigned warp_ballot(bool p) { return __ballot_sync(0xffffffffu, p); }
PT_FN int warp_sum(int x) {
  for (int o = 16; o > 0; o >>= 1) x += __shfl_xor_sync(0xffffffffu, x, o);
  return x;
}
PT_FN real warp_max(real x) {
  for (int o = 16; o > 0; o >>= 1) {
    const real y = __shfl_xor_sync(0xffffffffu, x, o);
    x = y > x ? y : x;
  }
  return x;
}
// The least (v, i) over the lanes (i < 0: none), lexicographic, broadcast from lane 0 so that every
// lane holds the same answer.
PT_FN void warp_argmin(real& v, int& i) {
  for (int o = 16; o > 0; o >>= 1) {
    real ov = __shfl_xor_sync(0xffffffffu, v, o);
    int oi = __shfl_xor_sync(0xffffffffu, i, o);
    if (oi >= 0 && (i < 0 || ov < v || (ov == v && oi < i))) {
      v = ov;
      i = oi;
    }
  }
  v = __shfl_sync(0xffffffffu, v, 0);
  i = __shfl_sync(0xffffffffu, i, 0);
}
PT_FN int bit_count32(unsigned m) { return __popc(m); }
#else
#define PT_LANES 1
PT_FN int lane_id() { return 0; }
PT_FN void warp_sync() {}
PT_FN unsigned warp_ballot(bool p) { return p ? 1u : 0u; }
PT_FN int warp_sum(int x) { return x; }
PT_FN real warp_max(real x) { return x; }
PT_FN void warp_argmin(real&, int&) {}
PT_FN int bit_count32(unsigned m) { return __builtin_popcount(m); }
#endif

// body(i) for every i < n, shared among the lanes.
template <class Body>
PT_FN void par_for(int n, Body body) {
  for (int i = lane_id(); i < n; i += PT_LANES) body(i);
  warp_sync();
}

// The sum over i < n of body(i) (an int), shared among the lanes; every lane gets the sum.
template <class Body>
PT_FN int par_sum(int n, Body body) {
  int acc = 0;
  for (int i = lane_id(); i < n; i += PT_LANES) acc += body(i);
  warp_sync();
  return warp_sum(acc);
}

// emit(i, rank) for every i < n with pred(i), rank counting those before it in ascending i (stream
// compaction by ballots); returns how many there are, in every lane.
template <class Pred, class Emit>
PT_FN int compact(int n, Pred pred, Emit emit) {
  int count = 0;
  const unsigned below = (1u << lane_id()) - 1u;
  for (int base = 0; base < n; base += PT_LANES) {
    const int i = base + lane_id();
    const bool p = i < n && pred(i);
    const unsigned mask = warp_ballot(p);
    if (p) emit(i, count + bit_count32(mask & below));
    count += bit_count32(mask);
  }
  warp_sync();
  return count;
}

// A warp's polytope, as arrays in its scratch area: facet rows of PT_FACETS slots (fn, nbr and fv one
// row per coordinate), the vertices, the horizon's rows of PT_HORIZON and the visible list.
struct Scratch {
  unsigned long long* fmask;
  real *fn, *fb, *fdist, *ferr, *vert, *hz_n, *hz_b, *hz_e;
  short *nbr, *hz_f, *hz_g, *hz_slot, *hz_m, *vis;
  unsigned char *fv, *fstate, *hz_c, *hz_cg, *hz_v;
};

// Carves the scratch area at `base` (8-byte aligned), largest elements first; returns the bytes used
// (base may be null to count).
PT_FN unsigned long long scratch_layout(unsigned char* base, Scratch& S) {
  unsigned long long at = 0;
  auto take = [&](unsigned long long bytes) {
    unsigned char* p = base ? base + at : nullptr;
    at += (bytes + 7ull) & ~7ull;
    return p;
  };
  const unsigned long long F = PT_FACETS, H = PT_HORIZON, R = sizeof(real);
  S.fmask = (unsigned long long*)take(8 * F);
  S.fn = (real*)take(R * DIM * F);
  S.fb = (real*)take(R * F);
  S.fdist = (real*)take(R * F);
  S.ferr = (real*)take(R * F);
  S.vert = (real*)take(R * DIM * MAXV);
  S.hz_n = (real*)take(R * DIM * H);
  S.hz_b = (real*)take(R * H);
  S.hz_e = (real*)take(R * H);
  S.nbr = (short*)take(2 * 6 * F);
  S.hz_f = (short*)take(2 * H);
  S.hz_g = (short*)take(2 * H);
  S.hz_slot = (short*)take(2 * H);
  S.hz_m = (short*)take(2 * 5 * H);
  S.vis = (short*)take(2 * PT_VISIBLE);
  S.fv = (unsigned char*)take(6 * F);
  S.fstate = (unsigned char*)take(F);
  S.hz_c = (unsigned char*)take(H);
  S.hz_cg = (unsigned char*)take(H);
  S.hz_v = (unsigned char*)take(5 * H);
  return at;
}

PT_FN real dot6_column(const real* rows, int stride, int j, const real* b) {
  real acc = rows[j] * b[0];
  for (int c = 1; c < DIM; ++c) acc = acc + rows[c * stride + j] * b[c];
  return acc;
}

// `g` is the warp's own (CUDA: shared memory): the lanes share the setup's loops and read it from there,
// so that it is held once, not in every lane's local memory.
PT_FN Output solve_warp(const real* points, const real* normals, real mu, real rho, const real* edge_cs,
                        real tol, int max_iter, int sign_only, int k_edges, const Scratch& S,
                        Setup& g) {
  const bool exact = k_edges == 0;
  Output out;
  if (!setup_grasp<PT_LANES>(points, normals, mu, rho, edge_cs, g, out)) {
    if (out.thin >= 0) deficient_bound(g, exact, tol, out);
    return out;
  }
  const real atol = g.atol, plane_tol = g.plane_tol, bound_tol = g.bound_tol, round_tol = g.round_tol;
  const real* interior = g.interior;
  const int F = PT_FACETS, H = PT_HORIZON;
  real* const fn = S.fn;
  real* const fb = S.fb;
  real* const fdist = S.fdist;
  real* const ferr = S.ferr;
  unsigned long long* const fmask = S.fmask;
  short* const nbr = S.nbr;
  unsigned char* const fv = S.fv;
  unsigned char* const fstate = S.fstate;  // 0 free, 1 valid, 2 visible from the point being inserted
  real (*const vert)[DIM] = (real (*)[DIM])S.vert;
  short* const vis = S.vis;

  par_for(7, [&](int j) {
    unsigned char v[6];
    seed_facet_vertices(j, v);
    for (int c = 0; c < DIM; ++c) {
      vert[j][c] = g.vert[j][c];
      fn[c * F + j] = g.seed_n[j][c];
    }
    fb[j] = g.seed_b[j];
    ferr[j] = g.seed_e[j];
    fstate[j] = 1;
    for (int c = 0; c < 6; ++c) {
      fv[c * F + j] = v[c];
      nbr[c * F + j] = (short)v[c];  // across facet j's ridge without vertex v lies facet v
    }
    fmask[j] = vertex_mask(v);
  });
  int nv = 7, hw = 7, n_valid = 7;
  int jmin = 0;
  for (int j = 1; j < 7; ++j) jmin = g.seed_b[j] < g.seed_b[jmin] ? j : jmin;
  real lower = g.seed_b[jmin];
  real emax = seed_misfit_max(g);  // the largest misfit bound of any facet made so far (every lane)
  real b_hist = g.seed_b[jmin] - emax;
  real upper = (real)3.0e38;
  bool converged = false, overflow = false, inconsistent = false;
  int iterations = 0, checked = 0;

  while (iterations < max_iter) {
    real u[DIM], s[DIM];
    for (int c = 0; c < DIM; ++c) u[c] = fn[c * F + jmin];
    if (query(g, u, fb[jmin], exact, tol, sign_only, lower, upper, s)) {
      converged = true;
      ++iterations;
      break;
    }

    // Visibility of s, and the nearest facet among those that stay.
    out.scanned += hw;
    real near_b = 0;
    int near_f = -1;
    const int n_vis = compact(
        hw,
        [&](int f) {
          if (!fstate[f]) return false;
          real d = dot6_column(fn, F, f, s) - fb[f];
          fdist[f] = d;
          if (d > atol) return true;
          if (near_f < 0 || fb[f] < near_b) {
            near_b = fb[f];
            near_f = f;
          }
          return false;
        },
        [&](int f, int rank) {
          fstate[f] = 2;  // only this lane reads slot f's state in this loop
          if (rank < PT_VISIBLE) vis[rank] = (short)f;
        });
    warp_argmin(near_b, near_f);
    out.max_visible = n_vis > out.max_visible ? n_vis : out.max_visible;
    // A capacity ran out: stop, bracket kept (the visible facets, in state 2, are still facets; the
    // next grasp uses slots from 0 up and reads only those it has written).
    if (!(n_vis > 0 && n_vis <= PT_VISIBLE && nv < MAXV)) {
      overflow = true;
      break;
    }
    // Horizon ridges: a visible facet's ridge (k = 6 v + position) whose neighbour is not visible.
    const int n_hz = compact(
        6 * n_vis, [&](int k) { return fstate[nbr[(k % 6) * F + vis[k / 6]]] != 2; },
        [&](int k, int rank) {
          if (rank < H) {
            S.hz_f[rank] = vis[k / 6];
            S.hz_c[rank] = (unsigned char)(k % 6);
          }
        });
    out.max_horizon = n_hz > out.max_horizon ? n_hz : out.max_horizon;
    bool fits = n_hz <= H && n_hz <= PT_FACETS - n_valid + n_vis && n_hz >= 6;
    if (fits) {
      // Each horizon ridge: the facet across it, that facet's position of it, its vertices and the
      // new facet's plane (cone_horizon's first loop).  1 << 20: inconsistent adjacency.
      const int res = par_sum(n_hz, [&](int r) -> int {
        const int f = S.hz_f[r], c = S.hz_c[r];
        const int gf = nbr[c * F + f];
        const unsigned long long extra = fmask[gf] & ~fmask[f];
        if (bit_count(extra) != 1) return 1 << 20;
        const int cg = bit_count(fmask[gf] & (extra - 1));
        if (nbr[cg * F + gf] != f) return 1 << 20;
        S.hz_g[r] = (short)gf;
        S.hz_cg[r] = (unsigned char)cg;
        unsigned char* ridge = S.hz_v + 5 * r;
        for (int k = 0; k < 5; ++k) ridge[k] = fv[(k + (k >= c ? 1 : 0)) * F + f];
        real nf[DIM], ng[DIM], n[DIM], b;
        for (int c2 = 0; c2 < DIM; ++c2) {
          nf[c2] = fn[c2 * F + f];
          ng[c2] = fn[c2 * F + gf];
        }
        int chk = 0;
        S.hz_e[r] = ridge_plane(nf, fdist[f], ferr[f], ng, fdist[gf], ferr[gf], vert, ridge, s,
                                interior, plane_tol, bound_tol, round_tol, n, &b, &chk);
        for (int c2 = 0; c2 < DIM; ++c2) S.hz_n[c2 * H + r] = n[c2];
        S.hz_b[r] = b;
        return chk;
      });
      checked += res & ((1 << 20) - 1);
      fits = res < (1 << 20);
      if (fits) {
        // Mark the horizon crossings; free the visible slots (the walks read neither fstate nor
        // anything written here but the marks, after the loop).
        par_for(n_hz > n_vis ? n_hz : n_vis, [&](int r) {
          if (r < n_hz) nbr[S.hz_c[r] * F + S.hz_f[r]] = (short)(-(r + 1));
          if (r < n_vis) fstate[vis[r]] = 0;
        });
        // The rotation walks (cone_horizon's second loop), one per new facet and ridge through s.
        const int bad = par_sum(5 * n_hz, [&](int k) -> int {
          const int r = k / 5, i = k % 5;
          const int f = S.hz_f[r], c = S.hz_c[r];
          int nx = nbr[(i + (i >= c ? 1 : 0)) * F + f];
          int cur = f, o = fv[c * F + f];
          for (int step = 0; nx >= 0; ++step) {
            const unsigned long long extra = fmask[nx] & ~fmask[cur];
            if (extra == 0 || step >= n_vis) return 1;
            const int e = o;
            o = lowest_bit(extra);
            cur = nx;
            nx = nbr[bit_count(fmask[cur] & ((1ull << e) - 1)) * F + cur];
          }
          S.hz_m[i * H + r] = (short)(-nx - 1);
          return 0;
        });
        fits = bad == 0;
      }
      inconsistent = !fits;
    }
    if (!fits) {  // stop, bracket kept: the visible facets, freed before the walks, are facets again
      par_for(n_vis, [&](int r) { fstate[vis[r]] = 1; });
      overflow = true;
      break;
    }
    // The new facets take the lowest free slots: the visible ones just freed, those freed before
    // (below hw), then hw up.
    const int n_free = compact(
        hw + n_hz, [&](int f) { return f >= hw || fstate[f] == 0; },
        [&](int f, int rank) {
          if (rank < n_hz) S.hz_slot[rank] = (short)f;
        });
    const int free_below = n_free - n_hz;
    hw += free_below < n_hz ? n_hz - free_below : 0;
    real lane_emax = emax;
    par_for(n_hz, [&](int r) {
      const int t = S.hz_slot[r];
      unsigned char v[6];
      for (int i = 0; i < 5; ++i) v[i] = S.hz_v[5 * r + i];
      v[5] = (unsigned char)nv;
      for (int i = 0; i < 6; ++i) fv[i * F + t] = v[i];
      fmask[t] = vertex_mask(v);
      for (int c = 0; c < DIM; ++c) fn[c * F + t] = S.hz_n[c * H + r];
      const real bt = S.hz_b[r];
      fb[t] = bt;
      ferr[t] = S.hz_e[r];
      lane_emax = S.hz_e[r] > lane_emax ? S.hz_e[r] : lane_emax;
      fstate[t] = 1;
      if (near_f < 0 || bt < near_b || (bt == near_b && t < near_f)) {
        near_b = bt;
        near_f = t;
      }
      for (int i = 0; i < 5; ++i) nbr[i * F + t] = S.hz_slot[S.hz_m[i * H + r]];
      nbr[5 * F + t] = S.hz_g[r];
      nbr[S.hz_cg[r] * F + S.hz_g[r]] = (short)t;
      if (r == 0)
        for (int c = 0; c < DIM; ++c) vert[nv][c] = s[c];
    });
    warp_argmin(near_b, near_f);
    emax = warp_max(lane_emax);
    n_valid += n_hz - n_vis;
    jmin = near_f;
    b_hist = near_b - emax > b_hist ? near_b - emax : b_hist;
    out.created += n_hz;
    ++nv;
    ++iterations;
  }

  // The least facet certificate over the final polytope (finish), over the lanes.
  auto certificate = [&](int f) {
    unsigned char v[6];
    real n[DIM];
    for (int c = 0; c < 6; ++c) v[c] = fv[c * F + f];
    for (int c = 0; c < DIM; ++c) n[c] = fn[c * F + f];
    return facet_certificate(n, fb[f], ferr[f], vert, v, g.atol);
  };
  real b_cert = certificate(jmin);
  int f_cert = jmin;
  for (int f = lane_id(); f < hw; f += PT_LANES)
    if (fstate[f] != 0 && fb[f] - ferr[f] < b_cert) {
      const real c = certificate(f);
      if (c < b_cert) {
        b_cert = c;
        f_cert = f;
      }
    }
  warp_argmin(b_cert, f_cert);
  finish(fb[jmin], b_cert, b_hist, lower, upper, atol, tol, converged, overflow, inconsistent,
         iterations, n_valid, out);
  out.checked = checked;
  return out;
}
#endif  // PT_WARP

// points, normals [batch, PT_M, 3]; mu, rho [batch]; edge_cs [PT_POOL / PT_M, 2] (cos, sin of the pool
// points' angles on each disk); lower, upper [batch]; ints [batch, 8]
// (flags, iterations, n_facets, max_visible, max_horizon, scanned, created, checked).  k_edges = 0:
// exact cones.
#ifdef __CUDACC__
#ifndef PT_BLOCK
#define PT_BLOCK 128  // threads per block (the launch must use this many)
#endif
#ifndef PT_MIN_BLOCKS
#define PT_MIN_BLOCKS 1  // resident blocks per multiprocessor the compiler must allow (caps registers)
#endif
#ifndef PT_PERSISTENT
#define PT_PERSISTENT 0  // 1: each thread takes the next grasp from a counter until none is left
#endif
#if PT_WARP
static_assert(PT_BLOCK % 32 == 0, "the warp driver needs whole warps");
// Persistent warps: each takes the next grasp from the counter `next` (zeroed) until none is left.
// `scratch` holds PT_SCRATCH bytes for every warp of the grid.
extern "C" __global__ void __launch_bounds__(PT_BLOCK, PT_MIN_BLOCKS)
    epa_quality_warp(const real* points, const real* normals, const real* mu, const real* rho,
                     const real* edge_cs, real tol, int max_iter, int sign_only, int k_edges,
                     long long batch, real* lower, real* upper, int* ints, unsigned long long* next,
                     unsigned char* scratch) {
  const long long warp = ((long long)blockIdx.x * blockDim.x + threadIdx.x) >> 5;
  Scratch S;
  scratch_layout(scratch + warp * (long long)PT_SCRATCH, S);
  __shared__ Setup setups[PT_BLOCK / 32];
  Setup& g = setups[threadIdx.x >> 5];
  for (;;) {
    unsigned long long taken = 0;
    if (lane_id() == 0) taken = atomicAdd(next, 1ull);
    const long long b = (long long)__shfl_sync(0xffffffffu, taken, 0);
    if (b >= batch) return;
    Output o = solve_warp(points + 3 * PT_M * b, normals + 3 * PT_M * b, mu[b], rho[b], edge_cs, tol,
                          max_iter, sign_only, k_edges, S, g);
    if (lane_id() == 0) store(b, o, lower, upper, ints);
    warp_sync();  // every lane is done with g before the lanes set up the next grasp in it
  }
}
#else
// `next` (one zeroed counter) is used only by the persistent variant: a thread whose grasp converged
// early takes another instead of idling until the slowest lane of its warp is done.
extern "C" __global__ void __launch_bounds__(PT_BLOCK, PT_MIN_BLOCKS)
    epa_quality(const real* points, const real* normals, const real* mu, const real* rho,
                const real* edge_cs, real tol, int max_iter, int sign_only, int k_edges,
                long long batch, real* lower, real* upper, int* ints, unsigned long long* next) {
#if PT_PERSISTENT
  for (;;) {
    long long b = (long long)atomicAdd(next, 1ull);
    if (b >= batch) return;
    Output o = solve(points + 3 * PT_M * b, normals + 3 * PT_M * b, mu[b], rho[b], edge_cs, tol,
                     max_iter, sign_only, k_edges);
    store(b, o, lower, upper, ints);
  }
#else
  (void)next;
  long long b = (long long)blockIdx.x * blockDim.x + threadIdx.x;
  if (b >= batch) return;
  Output o = solve(points + 3 * PT_M * b, normals + 3 * PT_M * b, mu[b], rho[b], edge_cs, tol,
                   max_iter, sign_only, k_edges);
  store(b, o, lower, upper, ints);
#endif
}
#endif  // PT_WARP
#else
extern "C" void epa_quality_host(const real* points, const real* normals, const real* mu,
                                 const real* rho, const real* edge_cs, real tol, int max_iter,
                                 int sign_only, int k_edges,
                                 long long batch, real* lower, real* upper, int* ints) {
#pragma omp parallel for schedule(dynamic, 16)
  for (long long b = 0; b < batch; ++b) {
    Output o = solve(points + 3 * PT_M * b, normals + 3 * PT_M * b, mu[b], rho[b], edge_cs, tol,
                     max_iter, sign_only, k_edges);
    store(b, o, lower, upper, ints);
  }
}
#if PT_WARP
// The warp driver emulated on the host with one lane (tests): the same arguments as epa_quality_host.
extern "C" void epa_quality_warp_host(const real* points, const real* normals, const real* mu,
                                      const real* rho, const real* edge_cs, real tol, int max_iter,
                                      int sign_only, int k_edges, long long batch, real* lower,
                                      real* upper, int* ints) {
#pragma omp parallel
  {
    Scratch S;
    unsigned long long* area = new unsigned long long[(scratch_layout(nullptr, S) + 7) / 8];
    scratch_layout((unsigned char*)area, S);
#pragma omp for schedule(dynamic, 16)
    for (long long b = 0; b < batch; ++b) {
      Setup g;
      Output o = solve_warp(points + 3 * PT_M * b, normals + 3 * PT_M * b, mu[b], rho[b], edge_cs,
                            tol, max_iter, sign_only, k_edges, S, g);
      store(b, o, lower, upper, ints);
    }
    delete[] area;
  }
}

// Bytes of one warp's scratch area (the tests check native._warp_scratch_bytes against it).
extern "C" long long epa_warp_scratch_bytes() {
  Scratch S;
  return (long long)scratch_layout(nullptr, S);
}
#endif  // PT_WARP
#endif
