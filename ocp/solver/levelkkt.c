/*
 * levelkkt: a sparse symmetric indefinite LDL^T factorisation for Ipopt's KKT systems, behind
 * the calling convention of Ipopt's MA27 interface (ma27id/ma27ad/ma27bd/ma27cd), so that the
 * Ipopt CasADi ships loads it at run time with the options linear_solver=ma27 and hsllib=<this
 * library>. None of HSL's code is used or needed: only the four entry points' argument lists and
 * the meaning of the INFO entries Ipopt reads are those of MA27.
 *
 * The method suits matrices whose graph is long and thin, as the lap NLP's is (a chain of nodes
 * closed into a ring):
 *   - analysis: breadth-first level sets of the matrix graph from a pseudo-peripheral vertex
 *     (George and Liu, "Computer Solution of Large Sparse Positive Definite Systems", 1981).
 *     Every edge joins a level to itself or to a neighbouring level, so the matrix in level
 *     order is block tridiagonal. In each level the vertices with no neighbour in the next
 *     level (interior) come before those with one (frontier). A ring's levels hold two strands;
 *     one strand is cut (ring_cut) and the cut carried as a border, so that the levels of the
 *     remaining path hold one.
 *   - factorisation: level by level, a dense block holding the previous level's Schur complement
 *     and the level's entries; the previous level's vertices and the level's interior ones are
 *     eliminated with 1x1 and 2x2 pivots chosen by the threshold test of Duff and Reid (ACM TOMS
 *     9, 1983, the test MA27 uses, with Ipopt's pivot tolerance); a candidate that fails the test
 *     is delayed into the next level's block. At the last level (or where delays pile up)
 *     what is left is eliminated by Bunch-Kaufman partial pivoting (Bunch and Kaufman, Math.
 *     Comp. 31, 1977). The inertia
 *     is the count of negative eigenvalues of the 1x1 and 2x2 pivots (Sylvester's law).
 *   - solves: forward and backward substitution level by level.
 *
 * Dense rows (vertices of a degree far above the mean, such as the design variables of the
 * simultaneous lap-and-design NLP, coupled to every node) would merge all levels into one; they
 * are taken out of the graph before the levels are formed and carried, like the cut, through
 * every block to the last.
 *
 * Storage: everything the solves need lives in the arrays A and IW that Ipopt owns (IW also
 * keeps each entry's bucket for the next factorisation of the pattern); the level structure
 * lives in IKEEP. The only state kept between calls is a cache of the last few analyses, keyed
 * by the whole pattern (Ipopt analyses the same pattern at every solve).
 */
#include <math.h>
#include <pthread.h>
#include <stdlib.h>
#include <string.h>

#define MAGIC 0x4c4b4b54 /* "LKKT" */
#define FRONT_BIT (1 << 30)
#define START_BIT (1 << 29)
#define BORDER_BIT (1 << 28)
#define RELEASE_BIT (1 << 27)
#define DENSE_BIT (1 << 26)
#define VAR_MASK (DENSE_BIT - 1)
#define CUT_MARK (1 << 28)
#define BUCKET_TAG 0x424b5453 /* "BKTS" */

/* the analyses cache's lock and the numbers that tell one analysis from another */
static pthread_mutex_t cache_lock = PTHREAD_MUTEX_INITIALIZER; /* solves in several threads */
static int analysis_ids = 0;
#define ISOLATED_CHUNK 16
#define BK_ALPHA 0.6403882032022076 /* (1 + sqrt(17)) / 8 */

/* ------------------------------------------------------------------------------------------ */
/* analysis                                                                                   */

typedef struct {
    int n;
    int *ptr, *adj; /* symmetric adjacency without the diagonal */
} graph;

static int build_graph(int n, int nz, const int *irn, const int *icn, graph *g) {
    int *deg = calloc((size_t)n + 1, sizeof(int));
    if (!deg) return -1;
    for (int t = 0; t < nz; t++) {
        int i = irn[t] - 1, j = icn[t] - 1;
        if (i < 0 || j < 0 || i >= n || j >= n || i == j) continue;
        deg[i]++;
        deg[j]++;
    }
    int *ptr = malloc(((size_t)n + 1) * sizeof(int));
    int total = 0;
    for (int i = 0; i < n; i++) total += deg[i];
    int *adj = malloc(((size_t)total + 1) * sizeof(int));
    if (!ptr || !adj) { free(deg); free(ptr); free(adj); return -1; }
    ptr[0] = 0;
    for (int i = 0; i < n; i++) ptr[i + 1] = ptr[i] + deg[i];
    memcpy(deg, ptr, (size_t)n * sizeof(int));
    for (int t = 0; t < nz; t++) {
        int i = irn[t] - 1, j = icn[t] - 1;
        if (i < 0 || j < 0 || i >= n || j >= n || i == j) continue;
        adj[deg[i]++] = j;
        adj[deg[j]++] = i;
    }
    /* remove duplicate neighbours (compact in place) */
    int *mark = deg;
    for (int i = 0; i < n; i++) mark[i] = -1;
    int w = 0;
    for (int i = 0; i < n; i++) {
        int start = w;
        for (int p = ptr[i]; p < ptr[i + 1]; p++) {
            int j = adj[p];
            if (mark[j] == i) continue;
            mark[j] = i;
            adj[w++] = j;
        }
        ptr[i] = start;
    }
    ptr[n] = w;
    free(mark);
    g->n = n;
    g->ptr = ptr;
    g->adj = adj;
    return 0;
}

/* breadth-first search from root inside its component; fills order[] (from *len on) and
 * level[]; returns the number of levels */
static int bfs(const graph *g, int root, int *level, int *order, int *len) {
    int head = *len, tail = *len;
    order[tail++] = root;
    level[root] = 0;
    int depth = 0;
    while (head < tail) {
        int v = order[head++];
        if (level[v] > depth) depth = level[v];
        for (int p = g->ptr[v]; p < g->ptr[v + 1]; p++) {
            int u = g->adj[p];
            if (level[u] < 0) {
                level[u] = level[v] + 1;
                order[tail++] = u;
            }
        }
    }
    *len = tail;
    return depth + 1;
}

/* levels of one component, from a pseudo-peripheral root (George and Liu's algorithm) */
static int component_levels(const graph *g, int seed, int *level, int *order, int *len) {
    int base = *len;
    int root = seed;
    int nlev = bfs(g, root, level, order, len);
    for (int pass = 0; pass < 8; pass++) {
        /* a vertex of least degree in the last level */
        int best = -1, bestdeg = 1 << 30;
        for (int q = base; q < *len; q++) {
            int v = order[q];
            if (level[v] == nlev - 1) {
                int d = g->ptr[v + 1] - g->ptr[v];
                if (d < bestdeg) { bestdeg = d; best = v; }
            }
        }
        for (int q = base; q < *len; q++) level[order[q]] = -1;
        int l2 = base;
        int nlev2 = bfs(g, best, level, order, &l2);
        if (nlev2 > nlev) {
            nlev = nlev2;
            root = best;
            continue;
        }
        /* no longer: go back to the root of the deepest search */
        for (int q = base; q < l2; q++) level[order[q]] = -1;
        *len = base;
        nlev = bfs(g, root, level, order, len);
        break;
    }
    return nlev;
}

/*
 * A ring's level sets hold two strands (the lap's closure makes its graph a ring). Cutting one
 * strand makes the ring a path, whose level sets hold one strand: blocks about half as wide, at
 * the price of the cut's vertices carried through every block. The cut: the frontier of the
 * middle level's smaller piece, the pieces being the connected components of the three middle
 * levels' induced subgraph. Returns the number of cut vertices (0: the levels do not split).
 */
static int ring_cut(const graph *g, const int *level, const int *order, int base, int len,
                    int nlev, int *cut, int *comp, int *queue) {
    int j = nlev / 2;
    for (int q = base; q < len; q++) {
        int v = order[q];
        comp[v] = (level[v] >= j - 1 && level[v] <= j + 1) ? -1 : -2;
    }
    int ncomp = 0;
    for (int q = base; q < len; q++) {
        int v = order[q];
        if (comp[v] != -1) continue;
        int head = 0, tail = 0;
        queue[tail++] = v;
        comp[v] = ncomp;
        while (head < tail) {
            int w = queue[head++];
            for (int p = g->ptr[w]; p < g->ptr[w + 1]; p++) {
                int x = g->adj[p];
                if (comp[x] == -1) { comp[x] = ncomp; queue[tail++] = x; }
            }
        }
        ncomp++;
    }
    /* frontier vertices of level j per piece */
    int *count = calloc((size_t)ncomp + 1, sizeof(int));
    int pieces = 0;
    for (int q = base; q < len; q++) {
        int v = order[q];
        if (level[v] != j) continue;
        int front = 0;
        for (int p = g->ptr[v]; p < g->ptr[v + 1]; p++)
            if (level[g->adj[p]] == j + 1) { front = 1; break; }
        if (front) { if (count[comp[v]] == 0) pieces++; count[comp[v]]++; }
    }
    int best = -1;
    for (int c = 0; c < ncomp; c++)
        if (count[c] > 0 && (best < 0 || count[c] < count[best])) best = c;
    int ncut = 0;
    if (pieces >= 2) {
        for (int q = base; q < len; q++) {
            int v = order[q];
            if (level[v] != j || comp[v] != best) continue;
            for (int p = g->ptr[v]; p < g->ptr[v + 1]; p++)
                if (level[g->adj[p]] == j + 1) { cut[ncut++] = v; break; }
        }
    }
    free(count);
    return ncut;
}

/* the widest level of order[a..b) */
static int widest(const int *level, const int *order, int a, int b, int nlev) {
    int *cnt = calloc((size_t)nlev + 1, sizeof(int));
    int m = 0;
    for (int q = a; q < b; q++) {
        int c = ++cnt[level[order[q]]];
        if (c > m) m = c;
    }
    free(cnt);
    return m;
}

/* ma27id: default controls (only CNTL(1), the pivot tolerance, is read later) */
void ma27id_(int *icntl, double *cntl) {
    for (int i = 0; i < 30; i++) icntl[i] = 0;
    for (int i = 0; i < 5; i++) cntl[i] = 0.0;
    cntl[0] = 0.1;
}

/*
 * IKEEP layout (3N ints): ikeep[0] = MAGIC, ikeep[1] = N, ikeep[2 + q] for q < N: the q-th
 * vertex in level order (0-based) with FRONT_BIT set for frontier vertices and START_BIT set on
 * the first vertex of each level (and the border, release and dense bits); ikeep[2 + N]: the
 * widest block without delayed pivots; ikeep[3 + N]: the number of this analysis (one per
 * pattern in a process), which tags the buckets kept in IW.
 */
static void analyse(int *N, int *NZ, const int *irn, const int *icn, int *ikeep, int *nsteps,
                    int *info, double *ops) {
    int n = *N, nz = *NZ;
    for (int i = 0; i < 20; i++) info[i] = 0;
    *nsteps = 1;
    *ops = 0.0;
    if (n < 1 || nz < 0) { info[0] = -1; info[1] = n; return; }
    graph g;
    if (build_graph(n, nz, irn, icn, &g)) { info[0] = -3; info[1] = 0; return; }
    int *level = malloc((size_t)n * sizeof(int));
    int *order = malloc((size_t)n * sizeof(int));
    int *lev_of = malloc((size_t)n * sizeof(int));   /* global level index */
    int *cut = malloc((size_t)n * sizeof(int)), *comp = malloc((size_t)n * sizeof(int));
    int *queue = malloc((size_t)n * sizeof(int)), *members = malloc((size_t)n * sizeof(int));
    char *border = calloc((size_t)n, 1), *release = calloc((size_t)n + 1, 1);
    if (!level || !order || !lev_of || !cut || !comp || !queue || !members || !border || !release) {
        info[0] = -3;
        goto done;
    }
    for (int i = 0; i < n; i++) level[i] = -1;
    /* dense vertices: out of the graph, into the first level as a border carried to the end */
    char *dense = calloc((size_t)n, 1);
    if (!dense) { info[0] = -3; goto done; }
    int ndense = 0;
    {
        double mean = (double)g.ptr[n] / n;
        double limit = 10.0 * mean > 100.0 ? 10.0 * mean : 100.0;
        for (int v = 0; v < n; v++)
            if (g.ptr[v + 1] - g.ptr[v] > limit) { dense[v] = 1; ndense++; }
        if (ndense > 0 && ndense * 8 < n) {
            int w = 0;
            for (int v = 0; v < n; v++) {
                int start = w;
                if (!dense[v])
                    for (int p = g.ptr[v]; p < g.ptr[v + 1]; p++)
                        if (!dense[g.adj[p]]) g.adj[w++] = g.adj[p];
                g.ptr[v] = start;
            }
            g.ptr[n] = w;
            for (int v = 0; v < n; v++) if (dense[v]) level[v] = CUT_MARK; /* never visited */
        } else {
            for (int v = 0; v < n; v++) dense[v] = 0;
            ndense = 0;
        }
    }
    /* components, isolated vertices gathered in chunks */
    int len = 0, nlev_total = 0, widest_block = 0;
    int isolated_in_chunk = ISOLATED_CHUNK;
    for (int v = 0; v < n; v++) {
        if (level[v] >= 0) continue;
        if (g.ptr[v + 1] == g.ptr[v]) {
            if (isolated_in_chunk == ISOLATED_CHUNK) { nlev_total++; isolated_in_chunk = 0; }
            level[v] = 0;
            order[len++] = v;
            lev_of[v] = nlev_total - 1;
            isolated_in_chunk++;
            continue;
        }
        isolated_in_chunk = ISOLATED_CHUNK;
        int base = len;
        int nlev = component_levels(&g, v, level, order, &len);
        int ncut = nlev >= 8 ? ring_cut(&g, level, order, base, len, nlev, cut, comp, queue) : 0;
        if (ncut > 0) {
            /* the component without the cut: its pieces' levels, the cut as their border */
            int wide = widest(level, order, base, len, nlev);
            int clen = len - base;
            memcpy(members, order + base, (size_t)clen * sizeof(int));
            for (int q = 0; q < clen; q++) level[members[q]] = -1;
            for (int c = 0; c < ncut; c++) level[cut[c]] = CUT_MARK;
            int len2 = base, lev_base = nlev_total, wide2 = 0;
            for (int q = 0; q < clen; q++) {
                int w = members[q];
                if (level[w] >= 0) continue;
                int b0 = len2;
                int sub = component_levels(&g, w, level, order, &len2);
                int w2 = widest(level, order, b0, len2, sub);
                if (w2 > wide2) wide2 = w2;
                for (int r = b0; r < len2; r++) lev_of[order[r]] = lev_base + level[order[r]];
                lev_base += sub;
            }
            if (wide2 + ncut < wide) {
                for (int c = 0; c < ncut; c++) {
                    order[len2++] = cut[c];
                    lev_of[cut[c]] = nlev_total;
                    border[cut[c]] = 1;
                    level[cut[c]] = 0;
                }
                release[lev_base - 1] = 1;
                nlev_total = lev_base;
                continue;
            }
            /* no narrower: the plain levels again */
            for (int q = base; q < len2; q++) level[order[q]] = -1;
            for (int c = 0; c < ncut; c++) level[cut[c]] = -1;
            len = base;
            nlev = component_levels(&g, v, level, order, &len);
        }
        for (int q = base; q < len; q++) lev_of[order[q]] = nlev_total + level[order[q]];
        nlev_total += nlev;
    }
    if (nlev_total == 0) nlev_total = 1; /* only dense vertices */
    for (int v = 0; v < n; v++)
        if (dense[v]) { order[len++] = v; lev_of[v] = 0; border[v] = 2; }
    free(dense);
    /* sort by global level (counting sort), interior before frontier inside each level */
    {
        int *cnt = calloc((size_t)nlev_total * 2 + 1, sizeof(int));
        int *key = malloc((size_t)n * sizeof(int));
        if (!cnt || !key) { free(cnt); free(key); info[0] = -3; goto done; }
        for (int v = 0; v < n; v++) {
            int front = 0;
            for (int p = g.ptr[v]; p < g.ptr[v + 1]; p++)
                if (lev_of[g.adj[p]] > lev_of[v]) { front = 1; break; }
            key[v] = 2 * lev_of[v] + (front || border[v]);
            cnt[key[v] + 1]++;
        }
        for (int k = 0; k < 2 * nlev_total; k++) cnt[k + 1] += cnt[k];
        for (int v = 0; v < n; v++) {
            int q = cnt[key[v]]++;
            int code = v;
            if (key[v] & 1) code |= FRONT_BIT;
            if (border[v]) code |= BORDER_BIT | FRONT_BIT;
            if (border[v] == 2) code |= DENSE_BIT;
            order[q] = code;
        }
        /* level starts; estimate of the factor's size without delays */
        double doubles = 0.0, ints = 0.0;
        int carried = 0, active = 0; /* frontier carried; border vertices carried */
        widest_block = 0;
        int q = 0;
        while (q < n) {
            int L = lev_of[order[q] & VAR_MASK];
            order[q] |= START_BIT;
            if (release[L]) order[q] |= RELEASE_BIT;
            int b = 0, f = 0, nb = 0;
            while (q < n && lev_of[order[q] & VAR_MASK] == L) {
                if (order[q] & BORDER_BIT) nb++;
                else if (order[q] & FRONT_BIT) f++;
                b++;
                q++;
            }
            int s = carried + active + b;
            if (s > widest_block) widest_block = s;
            int kept = f + (release[L] ? 0 : active + nb);
            int e = s - kept;
            doubles += (double)e * s + 2.0 * e;
            ints += 4.0 + s + 2.0 * e;
            *ops += (pow((double)s, 3) - pow((double)kept, 3)) / 3.0;
            carried = f;
            active = release[L] ? 0 : active + nb;
        }
        free(cnt);
        free(key);
        /* room for delayed pivots: a quarter more */
        double la = 1.25 * doubles + 64.0, li = 1.25 * ints + 64.0;
        if (la > 2.0e9 || li > 2.0e9) { info[0] = -4; info[1] = 0; goto done; }
        info[4] = (int)la;
        info[5] = (int)(li + 8.0 + (double)nlev_total + 1.0 + 3.0 * nz);
    }
    if (3 * n < n + 2) { info[0] = -1; goto done; }
    ikeep[0] = MAGIC;
    ikeep[1] = n;
    memcpy(ikeep + 2, order, (size_t)n * sizeof(int));
    if (3 * n >= n + 3) ikeep[2 + n] = widest_block;
    if (3 * n >= n + 4) {
        pthread_mutex_lock(&cache_lock);
        ikeep[3 + n] = ++analysis_ids;
        pthread_mutex_unlock(&cache_lock);
    }
done:
    free(cut); free(comp); free(queue); free(members); free(border); free(release);
    free(level);
    free(order);
    free(lev_of);
    free(g.ptr);
    free(g.adj);
}

/* the analyses of the last ANALYSES patterns: the pattern itself, and what ma27ad returns */
#define ANALYSES 4
static struct {
    int n, nz, info4, info5, used;
    int *irn, *icn, *ikeep;
    double ops;
} cache[ANALYSES];
static int cache_next = 0;

void ma27ad_(int *N, int *NZ, const int *irn, const int *icn, int *iw, int *liw, int *ikeep,
             int *iw1, int *nsteps, int *iflag, int *icntl, double *cntl, int *info, double *ops) {
    (void)iw; (void)liw; (void)iw1; (void)iflag; (void)icntl; (void)cntl;
    int n = *N, nz = *NZ;
    size_t kept = (size_t)(3 * n < n + 4 ? 3 * n : n + 4);
    pthread_mutex_lock(&cache_lock);
    for (int c = 0; c < ANALYSES; c++) {
        if (!cache[c].used || cache[c].n != n || cache[c].nz != nz) continue;
        if (memcmp(cache[c].irn, irn, (size_t)nz * sizeof(int)) || memcmp(cache[c].icn, icn, (size_t)nz * sizeof(int)))
            continue;
        for (int i = 0; i < 20; i++) info[i] = 0;
        info[4] = cache[c].info4;
        info[5] = cache[c].info5;
        *nsteps = 1;
        *ops = cache[c].ops;
        memcpy(ikeep, cache[c].ikeep, kept * sizeof(int));
        pthread_mutex_unlock(&cache_lock);
        return;
    }
    pthread_mutex_unlock(&cache_lock);
    analyse(N, NZ, irn, icn, ikeep, nsteps, info, ops);
    if (info[0] != 0 || n < 1 || nz < 1) return;
    int *a = malloc((size_t)nz * sizeof(int)), *b = malloc((size_t)nz * sizeof(int));
    int *k = malloc(kept * sizeof(int));
    if (!a || !b || !k) { free(a); free(b); free(k); return; }
    pthread_mutex_lock(&cache_lock);
    int c = cache_next;
    free(cache[c].irn); free(cache[c].icn); free(cache[c].ikeep);
    memcpy(a, irn, (size_t)nz * sizeof(int));
    memcpy(b, icn, (size_t)nz * sizeof(int));
    memcpy(k, ikeep, kept * sizeof(int));
    cache[c].irn = a; cache[c].icn = b; cache[c].ikeep = k;
    cache[c].n = n; cache[c].nz = nz; cache[c].info4 = info[4]; cache[c].info5 = info[5];
    cache[c].ops = *ops; cache[c].used = 1;
    cache_next = (c + 1) % ANALYSES;
    pthread_mutex_unlock(&cache_lock);
}

/* ------------------------------------------------------------------------------------------ */
/* factorisation                                                                              */

/* W: s x s, lower triangle in use (W[i*ld + j], i >= j) */
#define WL(i, j) ((i) >= (j) ? W[(size_t)(i) * ld + (j)] : W[(size_t)(j) * ld + (i)])

static double colmax_except(const double *W, int ld, int lo, int s, int k, int skip) {
    double m = 0.0;
    for (int p = lo; p < k; p++)
        if (p != skip) { double a = fabs(W[(size_t)k * ld + p]); if (a > m) m = a; }
    for (int p = k + 1; p < s; p++)
        if (p != skip) { double a = fabs(W[(size_t)p * ld + k]); if (a > m) m = a; }
    return m;
}

/* eliminate the 1x1 pivot k: column l = W[:,k] / d into Lcol (length s), update, zero row k */
/* (entries of W below index lo belong to eliminated rows and are zero) */
static void elim1(double *W, int ld, int lo, int s, int k, double *Lcol) {
    double d = W[(size_t)k * ld + k];
    double dinv = 1.0 / d;
    for (int p = lo; p < s; p++) Lcol[p] = (p == k) ? 0.0 : WL(p, k);
    /* W_pq -= W_pk W_qk / d for p >= q */
    for (int p = lo; p < s; p++) {
        double wp = Lcol[p];
        if (wp == 0.0) continue;
        double c = wp * dinv;
        double *row = W + (size_t)p * ld;
        for (int q = lo; q <= p; q++) row[q] -= c * Lcol[q];
    }
    for (int p = lo; p < s; p++) {
        if (p < k) W[(size_t)k * ld + p] = 0.0; else W[(size_t)p * ld + k] = 0.0;
        Lcol[p] *= dinv;
    }
}

/* eliminate the 2x2 pivot (k, m): columns into L1, L2 (length s); Dinv (a, b, c) */
static void elim2(double *W, int ld, int lo, int s, int k, int m, double *L1, double *L2,
                  double *dinv3) {
    double a = WL(k, k), b = WL(m, k), c = WL(m, m);
    double det = a * c - b * b;
    double ia = c / det, ib = -b / det, ic = a / det;
    dinv3[0] = ia; dinv3[1] = ib; dinv3[2] = ic;
    for (int p = lo; p < s; p++) {
        if (p == k || p == m) { L1[p] = 0.0; L2[p] = 0.0; continue; }
        L1[p] = WL(p, k);
        L2[p] = WL(p, m);
    }
    /* W_pq -= [w_pk w_pm] P^-1 [w_qk w_qm]^T */
    for (int p = lo; p < s; p++) {
        double u = L1[p], v = L2[p];
        if (u == 0.0 && v == 0.0) continue;
        double x = u * ia + v * ib, y = u * ib + v * ic; /* row p of W_:,km P^-1 */
        double *row = W + (size_t)p * ld;
        for (int q = lo; q <= p; q++) row[q] -= x * L1[q] + y * L2[q];
    }
    for (int p = lo; p < s; p++) {
        if (p < k) W[(size_t)k * ld + p] = 0.0; else W[(size_t)p * ld + k] = 0.0;
        if (p < m) W[(size_t)m * ld + p] = 0.0; else W[(size_t)p * ld + m] = 0.0;
        double u = L1[p], v = L2[p];
        L1[p] = u * ia + v * ib;
        L2[p] = u * ib + v * ic;
    }
}

static int neg_count_2x2(double a, double b, double c) {
    double det = a * c - b * b;
    if (det < 0.0) return 1;
    return (a + c < 0.0) ? 2 : 0;
}

/* one block's elimination: its dense matrix, the L columns and D^-1 entries so far (s + 2
 * doubles per pivot), the pivots' local indices and kinds, each local index's state (0
 * candidate, 1 kept, 2 eliminated), the first index not eliminated, the negative pivots */
typedef struct {
    double *W, *L;
    int ld, s, lo, ne, negs;
    int *piv, *kind, *state;
} block;

static void advance(block *B) {
    while (B->lo < B->s && B->state[B->lo] == 2) B->lo++;
}

static void take1(block *B, int k) {
    double *Lc = B->L + (size_t)B->ne * (B->s + 2);
    double d = B->W[(size_t)k * B->ld + k];
    elim1(B->W, B->ld, B->lo, B->s, k, Lc);
    Lc[B->s] = 1.0 / d;
    Lc[B->s + 1] = 0.0;
    if (d < 0.0) B->negs++;
    B->piv[B->ne] = k;
    B->kind[B->ne] = 1;
    B->ne++;
    B->state[k] = 2;
    advance(B);
}

static void take2(block *B, int k, int m) {
    const double *W = B->W;
    int ld = B->ld;
    double a = WL(k, k), b = WL(m, k), c = WL(m, m);
    double *L1 = B->L + (size_t)B->ne * (B->s + 2), *L2 = L1 + (B->s + 2);
    double d3[3];
    elim2(B->W, ld, B->lo, B->s, k, m, L1, L2, d3);
    L1[B->s] = d3[0]; L1[B->s + 1] = d3[1];
    L2[B->s] = d3[1]; L2[B->s + 1] = d3[2];
    B->negs += neg_count_2x2(a, b, c);
    B->piv[B->ne] = k; B->kind[B->ne] = 2;
    B->piv[B->ne + 1] = m; B->kind[B->ne + 1] = 3;
    B->ne += 2;
    B->state[k] = 2; B->state[m] = 2;
    advance(B);
}

/*
 * IW layout: iw[0] = MAGIC (a factorisation is stored), iw[1] = number of levels, iw[2] =
 * maxfrt, iw[3] = where the levels' headers start; iw[4..7] the tag of the kept buckets
 * (BUCKET_TAG, NZ, N, the analysis's number), then the buckets' starts (levels + 1), each
 * entry's bucket position (NZ) and the (row, column) of each position (2 NZ). Per level: s,
 * ne (the pivots), the offset of its factor in A (low and high 30 bits), var[s] (the global
 * vertex of each local index, pivots first, then the kept), kind[ne] (1: 1x1, 2 and 3: the first
 * and second of a 2x2). In A per level: the columns of L below the diagonal (column t from row
 * t + 1, packed), then two entries of D^-1 per pivot (1x1: 1/d, 0; 2x2: (a, b) and (b, c) of
 * the inverse).
 */
void ma27bd_(int *N, int *NZ, const int *irn, const int *icn, double *A, int *LA, int *iw,
             int *LIW, int *ikeep, int *nsteps, int *maxfrt, int *iw1, int *icntl, double *cntl,
             int *info) {
    (void)nsteps; (void)iw1; (void)icntl;
    int n = *N, nz = *NZ;
    long long la = *LA, liw = *LIW;
    for (int i = 0; i < 20; i++) info[i] = 0;
    if (ikeep[0] != MAGIC || ikeep[1] != n) { info[0] = -1; return; }
    if (liw > 8) iw[0] = 0; /* no factorisation until this one is complete */
    const int *order = ikeep + 2;
    /* delayed pivots that pile up beyond this block width are eliminated by Bunch-Kaufman at
     * once (a matrix that keeps failing the threshold test would otherwise grow one block to
     * the size of the matrix) */
    int force_width = (3 * n >= n + 3) ? 2 * ikeep[2 + n] + 32 : n + 1;
    double u = cntl[0];
    if (!(u > 1e-12)) u = 1e-12;
    if (u > 0.5) u = 0.5;

    /* level of each vertex, level starts */
    int *lev = malloc((size_t)n * sizeof(int));
    int *start = malloc(((size_t)n + 2) * sizeof(int));
    char *isborder = malloc((size_t)n + 1);
    int nlev = 0;
    for (int q = 0; q < n; q++) {
        if (order[q] & START_BIT) start[nlev++] = q;
        lev[order[q] & VAR_MASK] = nlev - 1;
        isborder[order[q] & VAR_MASK] = (order[q] & DENSE_BIT) ? 2 : (order[q] & BORDER_BIT) ? 1 : 0;
    }
    start[nlev] = n;
    /* the values, bucketed by the level whose block receives them: (value, row, column) in
     * bucket order, so that each level reads its entries in sequence. Where IW has room, every
     * entry's bucket stays there for the next factorisation of the pattern (tagged with its
     * analysis's number, iw[4..7]); else it is worked out here each time */
    long long region = 8 + (long long)nlev + 1 + 3LL * nz;
    int keep = (3 * n >= n + 4) && region + 64 < liw;
    double *val = malloc(((size_t)nz + 1) * sizeof(double));
    int *pos = malloc((size_t)n * sizeof(int));
    int *own = keep ? NULL : malloc(((size_t)nlev + 2 + 3 * (size_t)nz) * sizeof(int));
    int *bptr = keep ? iw + 8 : own;
    int *dest = bptr + nlev + 1, *bucket = dest + nz;
    if (!(keep && iw[4] == BUCKET_TAG && iw[5] == nz && iw[6] == n && iw[7] == ikeep[3 + n])) {
        memset(bptr, 0, ((size_t)nlev + 1) * sizeof(int));
        for (int t = 0; t < nz; t++) {
            int i = irn[t] - 1, j = icn[t] - 1;
            if (i < 0 || j < 0 || i >= n || j >= n) continue;
            int L = lev[i] > lev[j] ? lev[i] : lev[j];
            bptr[L + 1]++;
        }
        for (int L = 0; L < nlev; L++) bptr[L + 1] += bptr[L];
        int *fill = malloc(((size_t)nlev + 1) * sizeof(int));
        memcpy(fill, bptr, ((size_t)nlev + 1) * sizeof(int));
        for (int t = 0; t < nz; t++) {
            int i = irn[t] - 1, j = icn[t] - 1;
            if (i < 0 || j < 0 || i >= n || j >= n) { dest[t] = -1; continue; }
            int L = lev[i] > lev[j] ? lev[i] : lev[j];
            int d = fill[L]++;
            dest[t] = d;
            bucket[2 * d] = i;
            bucket[2 * d + 1] = j;
        }
        free(fill);
        if (keep) { iw[4] = BUCKET_TAG; iw[5] = nz; iw[6] = n; iw[7] = ikeep[3 + n]; }
    }
    for (int t = 0; t < nz; t++) if (dest[t] >= 0) val[dest[t]] = A[t];

    int cap = 64;
    double *W = malloc((size_t)cap * cap * sizeof(double));
    double *Lscr = malloc((size_t)cap * (cap + 2) * sizeof(double)); /* L columns by local index */
    int *newpos = malloc(((size_t)cap + 1) * sizeof(int)), *phys = malloc(((size_t)cap + 1) * sizeof(int));
    int *carried = malloc((size_t)n * sizeof(int)), ncarried = 0;
    int *locvar = malloc(((size_t)n + 1) * sizeof(int));
    int *state = malloc(((size_t)n + 1) * sizeof(int)); /* per local index: 0 candidate, 1 kept, 2 done */
    double *S = NULL; /* Schur complement of the kept (ncarried x ncarried) */
    int scap = 0;
    long long aoff = 0, ioff = keep ? region : 8, ioff0 = ioff;
    int negs = 0, rank = 0, singular = 0, mf = 1;
    int status = 0;
    for (int L = 0; L < nlev; L++) {
        int b = start[L + 1] - start[L];
        int s = ncarried + b;
        if (s > cap) {
            while (cap < s) cap *= 2;
            free(W); free(Lscr); free(newpos); free(phys);
            W = malloc((size_t)cap * cap * sizeof(double));
            Lscr = malloc((size_t)cap * (cap + 2) * sizeof(double));
            newpos = malloc(((size_t)cap + 1) * sizeof(int));
            phys = malloc(((size_t)cap + 1) * sizeof(int));
        }
        int ld = s;
        if (s > mf) mf = s;
        memset(W, 0, (size_t)s * s * sizeof(double));
        /* local order: the candidates (carried, then the level's interior), then the kept
         * (carried border vertices, then the level's frontier), so that pivots taken in order
         * leave the factor's columns contiguous */
        int released = (order[start[L]] & RELEASE_BIT) != 0, last = (L == nlev - 1);
        {
            int r = 0;
            for (int pass = 0; pass < 2; pass++) {
                for (int p = 0; p < ncarried; p++) {
                    /* a cut's border until its component's end, a dense vertex until the last */
                    int kb = isborder[carried[p]];
                    int keep = !last && (kb == 2 || (kb == 1 && !released));
                    if (keep != pass) continue;
                    locvar[r] = carried[p]; pos[carried[p]] = r; state[r] = keep; r++;
                }
                for (int q = 0; q < b; q++) {
                    int code = order[start[L] + q];
                    int keep = (code & FRONT_BIT) && !last;
                    if (keep != pass) continue;
                    int v = code & VAR_MASK;
                    locvar[r] = v; pos[v] = r; state[r] = keep; r++;
                }
            }
            for (int p = 0; p < ncarried; p++) {
                int a = pos[carried[p]];
                for (int q = 0; q <= p; q++) {
                    int c = pos[carried[q]];
                    double v = S[(size_t)p * ncarried + q];
                    if (a >= c) W[(size_t)a * ld + c] = v; else W[(size_t)c * ld + a] = v;
                }
            }
        }
        for (int t = bptr[L]; t < bptr[L + 1]; t++) {
            int pi = pos[bucket[2 * t]], pj = pos[bucket[2 * t + 1]];
            if (pi >= pj) W[(size_t)pi * ld + pj] += val[t]; else W[(size_t)pj * ld + pi] += val[t];
        }
        /* room: the worst case, every candidate eliminated */
        int ncand = 0;
        for (int p = 0; p < s; p++) if (state[p] == 0) ncand++;
        long long need_a = aoff + (long long)ncand * (s + 2);
        long long need_i = ioff + 4 + s + 2LL * ncand;
        if (need_a > la || need_i > liw) {
            /* an estimate for all levels from here, as if every later level were this one */
            double frac = (double)(nlev - L) / nlev;
            status = (need_a > la) ? -4 : -3;
            long long want = (need_a > la) ? (long long)(need_a + frac * 1.5 * (double)la) + 1024
                                           : (long long)(need_i + frac * 1.5 * (double)liw) + 1024;
            info[1] = want > 2000000000LL ? 2000000000 : (int)want;
            break;
        }
        int *hdr = iw + ioff;
        hdr[0] = s;
        hdr[2] = (int)(aoff & 0x3fffffff);
        hdr[3] = (int)(aoff >> 30);
        int *var = hdr + 4;
        int *piv = phys;           /* local index of each pivot, in order */
        int *kind = var + s;
        block B = {W, Lscr, ld, s, 0, 0, 0, piv, kind, state};
        /* threshold pivoting over the candidates; failures stay for the next level */
        int progress = 1;
        while (progress) {
            progress = 0;
            for (int k = 0; k < s; k++) {
                if (state[k] != 0) continue;
                double akk = fabs(W[(size_t)k * ld + k]);
                double gk = colmax_except(W, ld, B.lo, s, k, -1);
                if (gk == 0.0 && akk == 0.0) {
                    /* a candidate's row is complete in its block: zero means a singular matrix */
                    singular = 1;
                    progress = 0;
                    break;
                }
                if (akk >= u * gk && akk > 0.0) {
                    take1(&B, k);
                    progress = 1;
                    continue;
                }
                /* 2x2 with the candidate of largest coupling */
                int m = -1;
                double best = 0.0;
                for (int p = 0; p < s; p++) {
                    if (p == k || state[p] != 0) continue;
                    double a = fabs(WL(p, k));
                    if (a > best) { best = a; m = p; }
                }
                if (m < 0) continue;
                double a = WL(k, k), bb = WL(m, k), c = WL(m, m);
                double det = a * c - bb * bb;
                if (det == 0.0) continue;
                double gk2 = colmax_except(W, ld, B.lo, s, k, m), gm2 = colmax_except(W, ld, B.lo, s, m, k);
                /* |P^-1| [gk2 gm2]^T <= 1/u, Duff and Reid's test */
                double t1 = (fabs(c) * gk2 + fabs(bb) * gm2) / fabs(det);
                double t2 = (fabs(bb) * gk2 + fabs(a) * gm2) / fabs(det);
                if (u * t1 > 1.0 || u * t2 > 1.0) continue;
                take2(&B, k, m);
                progress = 1;
            }
        }
        if (!singular && (last || s > force_width)) {
            /* Bunch-Kaufman on the candidates left */
            for (;;) {
                int k = -1;
                for (int p = 0; p < s; p++) if (state[p] == 0) { k = p; break; }
                if (k < 0) break;
                /* the largest remaining entry decides whether anything is left */
                double big = 0.0;
                int r = -1;
                for (int p = 0; p < s; p++) {
                    if (state[p] != 0) continue;
                    double a = fabs(WL(p, k));
                    if (p != k && a > big) { big = a; r = p; }
                }
                double akk = fabs(W[(size_t)k * ld + k]);
                if (akk == 0.0 && big == 0.0) {
                    /* no coupling to another candidate: a zero row is a singular matrix; one
                     * coupled to the kept only waits for the next block */
                    if (colmax_except(W, ld, B.lo, s, k, -1) == 0.0) { singular = 1; break; }
                    state[k] = 3;
                    continue;
                }
                int use2 = 0, m = -1, k1 = k;
                if (akk >= BK_ALPHA * big) {
                    k1 = k;
                } else {
                    double gr = 0.0;
                    for (int p = 0; p < s; p++) {
                        if (p == r || state[p] != 0) continue;
                        double a = fabs(WL(p, r));
                        if (a > gr) gr = a;
                    }
                    if (akk * gr >= BK_ALPHA * big * big) k1 = k;
                    else if (fabs(W[(size_t)r * ld + r]) >= BK_ALPHA * gr) k1 = r;
                    else { use2 = 1; m = r; }
                }
                if (!use2) take1(&B, k1);
                else take2(&B, k, m);
            }
            for (int p = 0; p < s; p++) if (state[p] == 3) state[p] = 0;
            if (last && !singular) for (int p = 0; p < s; p++) if (state[p] == 0) singular = 1;
        }
        int ne = B.ne;
        negs += B.negs;
        rank += ne;
        hdr[1] = ne;
        /* store in pivot order, then the kept in local order: L lower trapezoidal, packed by
         * columns (column t from row t + 1), then two entries of D^-1 per pivot */
        {
            int r = 0;
            for (int t = 0; t < ne; t++) newpos[piv[t]] = r++;
            for (int p = 0; p < s; p++) if (state[p] != 2) { newpos[p] = r++; piv[newpos[p]] = p; }
            for (int i = 0; i < s; i++) var[i] = locvar[piv[i]];
            double *out = A + aoff;
            int inorder = 1;
            for (int i = 0; i < s && inorder; i++) inorder = (piv[i] == i);
            for (int t = 0; t < ne; t++) {
                const double *Lc = Lscr + (size_t)t * (s + 2);
                if (inorder) {
                    memcpy(out, Lc + t + 1, (size_t)(s - t - 1) * sizeof(double));
                    out += s - t - 1;
                } else {
                    for (int i = t + 1; i < s; i++) *out++ = Lc[piv[i]];
                }
            }
            for (int t = 0; t < ne; t++) {
                const double *Lc = Lscr + (size_t)t * (s + 2);
                *out++ = Lc[s];
                *out++ = Lc[s + 1];
            }
            aoff = out - A;
        }
        ioff += 4 + s + ne;
        /* carry the kept (frontier and delayed) with their Schur complement */
        int nk = 0;
        for (int p = 0; p < s; p++) if (state[p] != 2) nk++;
        if (nk * nk > scap) { scap = nk * nk; free(S); S = malloc((size_t)scap * sizeof(double) + 8); }
        int a0 = 0;
        for (int p = 0; p < s; p++) if (state[p] != 2) newpos[a0++] = p;
        for (int a = 0; a < nk; a++) {
            const double *row = W + (size_t)newpos[a] * ld;
            double *srow = S + (size_t)a * nk;
            for (int c = 0; c <= a; c++) srow[c] = row[newpos[c]];
            carried[a] = locvar[newpos[a]];
        }
        ncarried = nk;
        if (singular) break;
    }
    if (status == 0) {
        iw[0] = MAGIC;
        iw[1] = nlev;
        iw[2] = mf;
        iw[3] = (int)ioff0;
        *maxfrt = mf;
        info[14] = negs;
        if (singular) { info[0] = 3; info[1] = rank; }
        info[8] = (int)(aoff > 2000000000LL ? 2000000000LL : aoff);
        info[9] = (int)ioff;
    } else {
        info[0] = status;
        iw[0] = 0;
    }
    free(lev); free(start); free(val); free(own); free(pos);
    free(W); free(carried); free(locvar); free(state); free(S);
    free(Lscr); free(newpos); free(phys); free(isborder);
}

/* ------------------------------------------------------------------------------------------ */
/* solves                                                                                     */

void ma27cd_(int *N, double *A, int *LA, int *iw, int *LIW, double *Wk, int *maxfrt,
             double *rhs, int *iw1, int *nsteps, int *icntl, int *info) {
    (void)N; (void)LA; (void)LIW; (void)Wk; (void)maxfrt; (void)iw1; (void)nsteps; (void)icntl;
    for (int i = 0; i < 20; i++) info[i] = 0;
    if (iw[0] != MAGIC) { info[0] = -1; return; }
    int nlev = iw[1], mf = iw[2];
    double *x = malloc(((size_t)mf + 1) * sizeof(double));
    int **hdrs = malloc(((size_t)nlev + 1) * sizeof(int *));
    long long ioff = iw[3];
    for (int L = 0; L < nlev; L++) {
        int *hdr = iw + ioff;
        hdrs[L] = hdr;
        ioff += 4 + hdr[0] + hdr[1];
    }
    /* forward: L y = b, then D^-1 */
    for (int L = 0; L < nlev; L++) {
        const int *hdr = hdrs[L];
        int s = hdr[0], ne = hdr[1];
        long long aoff = (long long)hdr[2] | ((long long)hdr[3] << 30);
        const int *var = hdr + 4, *kind = var + s;
        const double *Lc = A + aoff;
        for (int p = 0; p < s; p++) x[p] = rhs[var[p]];
        for (int t = 0; t < ne; t++) {
            int len = s - t - 1;
            if (kind[t] == 1) {
                double xt = x[t];
                double *y = x + t + 1;
                if (xt != 0.0) for (int i = 0; i < len; i++) y[i] -= Lc[i] * xt;
                Lc += len;
            } else {
                /* the pair (t, t + 1): column t's entry in row t + 1 is zero */
                const double *L2 = Lc + len;
                double xt = x[t], xu = x[t + 1];
                double *y = x + t + 2;
                for (int i = 0; i < len - 1; i++) y[i] -= Lc[i + 1] * xt + L2[i] * xu;
                Lc = L2 + (len - 1);
                t++;
            }
        }
        const double *Dv = Lc;
        for (int t = 0; t < ne; t++) {
            if (kind[t] == 1) {
                x[t] *= Dv[2 * t];
            } else {
                double xt = x[t], xu = x[t + 1];
                x[t] = Dv[2 * t] * xt + Dv[2 * t + 1] * xu;
                x[t + 1] = Dv[2 * t + 2] * xt + Dv[2 * t + 3] * xu;
                t++;
            }
        }
        for (int p = 0; p < s; p++) rhs[var[p]] = x[p];
    }
    /* backward: L^T x = z */
    for (int L = nlev - 1; L >= 0; L--) {
        const int *hdr = hdrs[L];
        int s = hdr[0], ne = hdr[1];
        long long aoff = (long long)hdr[2] | ((long long)hdr[3] << 30);
        const int *var = hdr + 4, *kind = var + s;
        /* column offsets from the end: column t starts at t (s - 1) - t (t - 1) / 2 */
        for (int p = 0; p < s; p++) x[p] = rhs[var[p]];
        for (int t = ne - 1; t >= 0; t--) {
            long long off = (long long)t * (s - 1) - (long long)t * (t - 1) / 2;
            const double *Lc = A + aoff + off;
            int len = s - t - 1;
            if (kind[t] == 1) {
                const double *y = x + t + 1;
                double acc = 0.0;
                for (int i = 0; i < len; i++) acc += Lc[i] * y[i];
                x[t] -= acc;
            } else {
                /* t is the second of the pair (t - 1, t) */
                long long off1 = (long long)(t - 1) * (s - 1) - (long long)(t - 1) * (t - 2) / 2;
                const double *L1 = A + aoff + off1 + 1; /* column t - 1 from row t + 1 */
                const double *y = x + t + 1;
                double a1 = 0.0, a2 = 0.0;
                for (int i = 0; i < len; i++) { a1 += L1[i] * y[i]; a2 += Lc[i] * y[i]; }
                x[t - 1] -= a1;
                x[t] -= a2;
                t--;
            }
        }
        for (int p = 0; p < s; p++) rhs[var[p]] = x[p];
    }
    free(x);
    free(hdrs);
}
