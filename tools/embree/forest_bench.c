/* Embree 3 baseline on the exact Sylva bench forest and rays.
 *
 * Reads a directory written by `cargo run --release --example forest_dump`
 * (meshes.bin, instances.bin, rays_{random,coherent}.bin and Sylva's hit
 * distances sylva_{random,coherent}.bin), builds one BLAS scene per
 * prototype (RTC_BUILD_QUALITY_HIGH) and one top scene with one instance
 * geometry per instance (world_from_instance, FLOAT3X4_COLUMN_MAJOR), then
 * traces each ray file with rtcIntersect1, one ray at a time, on exactly 2
 * pthreads that take chunks of 1024 rays from an atomic counter. Prints
 * Mrays/s wall (median of 5 runs), build times, memory, and how Embree's
 * hit distances agree with Sylva's ray for ray.
 *
 * usage: forest_bench DIR [robust 0|1] [top quality: high|medium]
 *        forest_bench DIR pt   (a render bench dump: the path tracer's rays;
 *                               FOREST_BENCH_PACKETS=1 instead: one at a time
 *                               against packets of 16, not checked against Sylva)
 * Environment: FOREST_BENCH_THREADS (default 2), FOREST_BENCH_ISA (cap
 * Embree's kernels, e.g. avx2; unset, the best the CPU has) and
 * FOREST_BENCH_BLAS=medium (prototypes without spatial splits).
 * Run by hand only (tools/embree/run.sh); nothing in CI uses it.
 */
#define _GNU_SOURCE
#include <embree3/rtcore.h>
#include <math.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <time.h>

#define CHUNK 1024
#define MAX_THREADS 64
/* Tracing threads: 2, or FOREST_BENCH_THREADS (tools/embree/pinned.sh runs
 * one thread pinned beside a one-thread Sylva run on the other core). */
static int THREADS = 2;
#define RUNS 5

static void die(const char *msg, const char *path) {
    fprintf(stderr, "forest_bench: %s %s\n", msg, path ? path : "");
    exit(1);
}

static void *read_all(const char *dir, const char *name, size_t *len) {
    char path[4096];
    snprintf(path, sizeof path, "%s/%s", dir, name);
    FILE *f = fopen(path, "rb");
    if (!f) die("cannot open", path);
    fseek(f, 0, SEEK_END);
    long n = ftell(f);
    fseek(f, 0, SEEK_SET);
    void *buf = malloc(n > 0 ? (size_t)n : 1);
    if (!buf || fread(buf, 1, (size_t)n, f) != (size_t)n) die("cannot read", path);
    fclose(f);
    *len = (size_t)n;
    return buf;
}

/* A kB field of /proc/self/status, in bytes. */
static long long status_bytes(const char *field) {
    FILE *f = fopen("/proc/self/status", "r");
    char line[256];
    long long v = 0;
    size_t k = strlen(field);
    while (f && fgets(line, sizeof line, f))
        if (strncmp(line, field, k) == 0 && line[k] == ':') v = atoll(line + k + 1) * 1024;
    if (f) fclose(f);
    return v;
}

static double cpu_now(void) {
    struct rusage u;
    getrusage(RUSAGE_SELF, &u);
    return u.ru_utime.tv_sec + u.ru_stime.tv_sec + 1e-6 * (u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}

static double now(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return t.tv_sec + 1e-9 * t.tv_nsec;
}

/* Embree's own allocation count, through its memory monitor. */
static atomic_llong mem_now, mem_peak;
static bool monitor(void *ptr, ssize_t bytes, bool post) {
    (void)ptr;
    (void)post;
    long long v = atomic_fetch_add(&mem_now, bytes) + bytes;
    long long p = atomic_load(&mem_peak);
    while (v > p && !atomic_compare_exchange_weak(&mem_peak, &p, v)) {
    }
    return true;
}

static void on_error(void *user, enum RTCError code, const char *str) {
    (void)user;
    fprintf(stderr, "embree error %d: %s\n", (int)code, str);
    exit(1);
}

struct job {
    RTCScene scene;
    const float *rays; /* 6 per ray, or 8 (with tnear, tfar) when pt is set */
    float *t;
    size_t count;
    atomic_size_t next;
    int pt;     /* rays from the render bench's dump: 8 floats a ray */
    int shadow; /* rtcOccluded1; t is 1 (blocked) or 0 */
};

static void *worker(void *arg) {
    struct job *j = arg;
    struct RTCIntersectContext ctx;
    rtcInitIntersectContext(&ctx);
    for (;;) {
        size_t begin = atomic_fetch_add(&j->next, CHUNK);
        if (begin >= j->count) break;
        size_t end = begin + CHUNK < j->count ? begin + CHUNK : j->count;
        for (size_t i = begin; i < end; i++) {
            const float *r = j->rays + (j->pt ? 8 : 6) * i;
            if (j->shadow) {
                struct RTCRay ray = {r[0], r[1], r[2], r[6], r[3], r[4], r[5], 0.0f, r[7],
                                     0xFFFFFFFFu, 0, 0};
                rtcOccluded1(j->scene, &ctx, &ray);
                j->t[i] = ray.tfar == -INFINITY ? 1.0f : 0.0f;
                continue;
            }
            struct RTCRayHit rh;
            rh.ray.org_x = r[0];
            rh.ray.org_y = r[1];
            rh.ray.org_z = r[2];
            rh.ray.dir_x = r[3];
            rh.ray.dir_y = r[4];
            rh.ray.dir_z = r[5];
            rh.ray.tnear = j->pt ? r[6] : 0.0f;
            rh.ray.tfar = j->pt ? r[7] : INFINITY;
            rh.ray.time = 0.0f;
            rh.ray.mask = 0xFFFFFFFFu;
            rh.ray.id = 0;
            rh.ray.flags = 0;
            rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
            rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
            rtcIntersect1(j->scene, &ctx, &rh);
            j->t[i] = rh.hit.geomID != RTC_INVALID_GEOMETRY_ID ? rh.ray.tfar : INFINITY;
        }
    }
    return NULL;
}

static double trace(RTCScene scene, const float *rays, float *t, size_t count, int pt,
                    int shadow) {
    struct job j = {scene, rays, t, count, 0, pt, shadow};
    pthread_t th[MAX_THREADS];
    double t0 = now();
    for (int k = 0; k < THREADS; k++) pthread_create(&th[k], NULL, worker, &j);
    for (int k = 0; k < THREADS; k++) pthread_join(th[k], NULL);
    return now() - t0;
}

static void trace_bench_rays(const char *dir, RTCScene top);
static void trace_pt(const char *dir, RTCScene top);
static void packets_pt(const char *dir, RTCScene top);

static int cmp_double(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

int main(int argc, char **argv) {
    if (argc < 2) die("usage: forest_bench DIR [robust 0|1] [high|medium]", NULL);
    const char *dir = argv[1];
    const char *threads = getenv("FOREST_BENCH_THREADS");
    if (threads && atoi(threads) >= 1 && atoi(threads) <= MAX_THREADS) THREADS = atoi(threads);
    /* "pt" as the second argument: the path tracer's rays (trace_pt). */
    int pt = argc > 2 && strcmp(argv[2], "pt") == 0;
    int robust = argc > 2 && !pt ? atoi(argv[2]) : 0;
    int top_medium = argc > 3 && strcmp(argv[3], "medium") == 0;

    size_t mlen, ilen;
    uint8_t *mb = read_all(dir, "meshes.bin", &mlen);
    uint8_t *ib = read_all(dir, "instances.bin", &ilen);
    if (ilen % 52) die("instances.bin size is not a multiple of 52 bytes in", dir);
    size_t ninst = ilen / 52;

    long long rss0 = status_bytes("VmRSS");
    /* FOREST_BENCH_ISA (sse4.2, avx, avx2, avx512) caps Embree's kernels;
       unset, Embree picks the best the CPU has (AVX-512 where present). */
    char config[128];
    const char *isa = getenv("FOREST_BENCH_ISA");
    snprintf(config, sizeof config, "threads=2,set_affinity=0%s%s", isa ? ",max_isa=" : "",
             isa ? isa : "");
    RTCDevice dev = rtcNewDevice(config);
    if (!dev) die("rtcNewDevice failed", NULL);
    rtcSetDeviceErrorFunction(dev, on_error, NULL);
    rtcSetDeviceMemoryMonitorFunction(dev, monitor, NULL);
    enum RTCSceneFlags flags = robust ? RTC_SCENE_FLAG_ROBUST : RTC_SCENE_FLAG_NONE;

    /* Bottom level: one scene per prototype. */
    double tb = now();
    uint32_t nmesh;
    memcpy(&nmesh, mb, 4);
    size_t off = 4;
    RTCScene *proto = calloc(nmesh, sizeof *proto);
    long long tris = 0;
    for (uint32_t m = 0; m < nmesh; m++) {
        uint32_t nv, nt;
        if (off + 8 > mlen) die("meshes.bin truncated in", dir);
        memcpy(&nv, mb + off, 4);
        memcpy(&nt, mb + off + 4, 4);
        off += 8;
        if (off + 12ull * nv + 12ull * nt > mlen) die("meshes.bin truncated in", dir);
        RTCGeometry g = rtcNewGeometry(dev, RTC_GEOMETRY_TYPE_TRIANGLE);
        float *v = rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3,
                                           12, nv);
        memcpy(v, mb + off, 12ull * nv);
        off += 12ull * nv;
        unsigned *ix = rtcSetNewGeometryBuffer(g, RTC_BUFFER_TYPE_INDEX, 0, RTC_FORMAT_UINT3,
                                               12, nt);
        memcpy(ix, mb + off, 12ull * nt);
        off += 12ull * nt;
        rtcCommitGeometry(g);
        proto[m] = rtcNewScene(dev);
        rtcSetSceneFlags(proto[m], flags);
        /* FOREST_BENCH_BLAS=medium: no spatial splits in the prototypes. */
        const char *bq = getenv("FOREST_BENCH_BLAS");
        rtcSetSceneBuildQuality(proto[m], bq && strcmp(bq, "medium") == 0
                                              ? RTC_BUILD_QUALITY_MEDIUM
                                              : RTC_BUILD_QUALITY_HIGH);
        rtcAttachGeometry(proto[m], g);
        rtcReleaseGeometry(g);
        rtcCommitScene(proto[m]);
        tris += nt;
    }
    double blas_s = now() - tb;

    /* Top level: one instance geometry per instance. */
    double tt = now();
    RTCScene top = rtcNewScene(dev);
    rtcSetSceneFlags(top, flags);
    rtcSetSceneBuildQuality(top, top_medium ? RTC_BUILD_QUALITY_MEDIUM : RTC_BUILD_QUALITY_HIGH);
    for (size_t i = 0; i < ninst; i++) {
        float xf[12];
        uint32_t p;
        memcpy(xf, ib + 52 * i, 48);
        memcpy(&p, ib + 52 * i + 48, 4);
        if (p >= nmesh) die("instance names an unknown prototype in", dir);
        RTCGeometry g = rtcNewGeometry(dev, RTC_GEOMETRY_TYPE_INSTANCE);
        rtcSetGeometryInstancedScene(g, proto[p]);
        rtcSetGeometryTransform(g, 0, RTC_FORMAT_FLOAT3X4_COLUMN_MAJOR, xf);
        rtcCommitGeometry(g);
        rtcAttachGeometry(top, g);
        rtcReleaseGeometry(g);
    }
    double attach_s = now() - tt;
    double tc = now();
    rtcCommitScene(top);
    double commit_s = now() - tc;
    double tlas_s = now() - tt;
    long long hwm = status_bytes("VmHWM"), rss1 = status_bytes("VmRSS");
    double rss_per = (double)(hwm - rss0) / (double)ninst;
    double rss_after_per = (double)(rss1 - rss0) / (double)ninst;
    double emb_per = (double)atomic_load(&mem_peak) / (double)ninst;
    double emb_now_per = (double)atomic_load(&mem_now) / (double)ninst;

    printf("embree %s robust=%d top=%s: %zu instances, %lld unique tris, BLAS build %.3f s, "
           "TLAS %.3f s (geometries %.3f + commit %.3f), RSS - RSS before: peak %.1f, after %.1f "
           "B/instance, "
           "Embree alloc peak %.1f / after %.1f B/instance\n",
           RTC_VERSION_STRING,
           robust, top_medium ? "medium" : "high", ninst, tris, blas_s, tlas_s, attach_s,
           commit_s, rss_per, rss_after_per, emb_per, emb_now_per);

    const char *packets = getenv("FOREST_BENCH_PACKETS");
    if (pt && packets && atoi(packets) != 0) {
        packets_pt(dir, top);
    } else if (pt) {
        trace_pt(dir, top);
    } else {
        trace_bench_rays(dir, top);
    }
    rtcReleaseScene(top);
    for (uint32_t m = 0; m < nmesh; m++) rtcReleaseScene(proto[m]);
    rtcReleaseDevice(dev);
    free(proto);
    free(mb);
    free(ib);
    return 0;
}

/* A ray file (`floats` f32 a ray) and Sylva's answers for it (one f32 a ray):
 * the ray count. */
static size_t read_rays(const char *dir, const char *rays_name, const char *hits_name,
                        size_t floats, float **rays, float **hits) {
    size_t rlen, hlen;
    *rays = read_all(dir, rays_name, &rlen);
    *hits = read_all(dir, hits_name, &hlen);
    size_t n = rlen / (4 * floats);
    if (rlen % (4 * floats) || hlen != 4 * n) die("ray and hit files disagree in", dir);
    return n;
}

/* The bench's random and coherent camera rays, checked against Sylva's hits. */
static void trace_bench_rays(const char *dir, RTCScene top) {
    const char *orders[2] = {"random", "coherent"};
    for (int o = 0; o < 2; o++) {
        char rname[64], hname[64];
        snprintf(rname, sizeof rname, "rays_%s.bin", orders[o]);
        snprintf(hname, sizeof hname, "sylva_%s.bin", orders[o]);
        float *rays, *ours;
        size_t n = read_rays(dir, rname, hname, 6, &rays, &ours);
        float *t = malloc(4 * n);
        double times[RUNS], cpu[RUNS];
        for (int k = 0; k < RUNS; k++) {
            double c0 = cpu_now();
            times[k] = trace(top, rays, t, n, 0, 0);
            cpu[k] = cpu_now() - c0;
        }
        qsort(times, RUNS, sizeof times[0], cmp_double);
        qsort(cpu, RUNS, sizeof cpu[0], cmp_double);
        double mrays = n / 1e6 / times[RUNS / 2];
        /* On a shared machine: rays per CPU-second times 2 ("2 free cores"). */
        double mrays_cpu = 2.0 * n / 1e6 / cpu[RUNS / 2];
        size_t hits = 0, agree = 0, emb_only = 0, sylva_only = 0, emb_far = 0, sylva_far = 0;
        double worst = 0;
        for (size_t i = 0; i < n; i++) {
            int he = isfinite(t[i]), hs = isfinite(ours[i]);
            hits += he;
            if (he && hs) {
                double d = fabs((double)t[i] - ours[i]) / fmax(fabs(t[i]), fabs(ours[i]));
                if (d <= 1e-3)
                    agree++;
                else if (t[i] > ours[i])
                    emb_far++;
                else
                    sylva_far++;
                if (d > worst) worst = d;
            } else if (he == hs) {
                agree++;
            } else if (he) {
                emb_only++;
            } else {
                sylva_only++;
            }
        }
        printf("embree %8s: %6.3f Mrays/s wall (median of %d, %d threads; min %.3f max %.3f s), "
               "%6.3f per 2 CPU-s, %zu hits of %zu; agree with Sylva within 1e-3 rel: %.5f%% "
               "(%zu differ: Embree farther %zu, Sylva farther %zu; worst rel diff %.3g), "
               "hit/miss disagreements %zu (Embree hit only %zu, Sylva hit only %zu)\n",
               orders[o], mrays, RUNS, THREADS, times[0], times[RUNS - 1], mrays_cpu, hits, n,
               100.0 * agree / n, emb_far + sylva_far, emb_far, sylva_far, worst,
               emb_only + sylva_only, emb_only, sylva_only);
        free(t);
        free(rays);
        free(ours);
    }
}

/* Rays idx[0..n) of `rays` (8 floats each) one at a time (packet 1) or in
 * packets of 16 consecutive ones (rtcIntersect16 / rtcOccluded16; one
 * thread), the context flagged coherent or not: seconds taken, answers in
 * t[idx[i]]. */
static double trace_subset(RTCScene top, const float *rays, const size_t *idx, size_t n,
                           int shadow, int packet, int coherent, float *t) {
    struct RTCIntersectContext ctx;
    rtcInitIntersectContext(&ctx);
    ctx.flags = coherent ? RTC_INTERSECT_CONTEXT_FLAG_COHERENT : RTC_INTERSECT_CONTEXT_FLAG_INCOHERENT;
    double t0 = now();
    for (size_t b = 0; b < n; b += (size_t)packet) {
        size_t m = n - b < (size_t)packet ? n - b : (size_t)packet;
        if (packet == 1) {
            const float *r = rays + 8 * idx[b];
            if (shadow) {
                struct RTCRay ray = {r[0], r[1], r[2], r[6], r[3], r[4], r[5], 0.0f, r[7],
                                     0xFFFFFFFFu, 0, 0};
                rtcOccluded1(top, &ctx, &ray);
                t[idx[b]] = ray.tfar == -INFINITY ? 1.0f : 0.0f;
            } else {
                struct RTCRayHit rh;
                memset(&rh, 0, sizeof rh);
                rh.ray = (struct RTCRay){r[0], r[1], r[2], r[6], r[3], r[4], r[5], 0.0f, r[7],
                                         0xFFFFFFFFu, 0, 0};
                rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
                rh.hit.instID[0] = RTC_INVALID_GEOMETRY_ID;
                rtcIntersect1(top, &ctx, &rh);
                t[idx[b]] = rh.hit.geomID != RTC_INVALID_GEOMETRY_ID ? rh.ray.tfar : INFINITY;
            }
            continue;
        }
        RTC_ALIGN(64) int valid[16]; /* Embree reads the mask as one 64-byte vector */
        struct RTCRayHit16 rh;
        for (int k = 0; k < 16; k++) {
            const float *r = rays + 8 * idx[b + (k < (int)m ? k : 0)];
            valid[k] = k < (int)m ? -1 : 0;
            rh.ray.org_x[k] = r[0];
            rh.ray.org_y[k] = r[1];
            rh.ray.org_z[k] = r[2];
            rh.ray.dir_x[k] = r[3];
            rh.ray.dir_y[k] = r[4];
            rh.ray.dir_z[k] = r[5];
            /* padding lanes empty too: Embree's stream path reads tnear <= tfar */
            rh.ray.tnear[k] = k < (int)m ? r[6] : INFINITY;
            rh.ray.tfar[k] = k < (int)m ? r[7] : -INFINITY;
            rh.ray.time[k] = 0.0f;
            rh.ray.mask[k] = 0xFFFFFFFFu;
            rh.ray.id[k] = 0;
            rh.ray.flags[k] = 0;
            rh.hit.geomID[k] = RTC_INVALID_GEOMETRY_ID;
            rh.hit.instID[0][k] = RTC_INVALID_GEOMETRY_ID;
        }
        if (shadow) {
            rtcOccluded16(valid, top, &ctx, &rh.ray);
            for (size_t k = 0; k < m; k++) t[idx[b + k]] = rh.ray.tfar[k] == -INFINITY ? 1.0f : 0.0f;
        } else {
            rtcIntersect16(valid, top, &ctx, &rh);
            for (size_t k = 0; k < m; k++)
                t[idx[b + k]] = rh.hit.geomID[k] != RTC_INVALID_GEOMETRY_ID ? rh.ray.tfar[k] : INFINITY;
        }
    }
    return now() - t0;
}

/* FOREST_BENCH_PACKETS=1 with `pt`: would packets help? The camera rays (those
 * from the first ray's origin: a pinhole), grouped in their order (a pixel's
 * samples are consecutive), then the other closest-hit rays and the shadow
 * rays, each in packets of 16 consecutive rays against one at a time, with
 * the context flagged coherent (Embree's packet-only walk) and not (where an
 * incoherent packet may fall back to single rays). */
static void packets_pt(const char *dir, RTCScene top) {
    size_t rlen, slen;
    float *rays = read_all(dir, "pt_closest.bin", &rlen);
    float *srays = read_all(dir, "pt_shadow.bin", &slen);
    if (rlen % 32 || slen % 32) die("pt_closest.bin or pt_shadow.bin is not 8 floats a ray in", dir);
    size_t n = rlen / 32, ns = slen / 32;
    size_t *cam = malloc(n * sizeof *cam), *other = malloc(n * sizeof *other);
    size_t *all_s = malloc(ns * sizeof *all_s);
    size_t nc = 0, no = 0;
    for (size_t i = 0; i < n; i++) {
        const float *r = rays + 8 * i;
        if (r[0] == rays[0] && r[1] == rays[1] && r[2] == rays[2])
            cam[nc++] = i;
        else
            other[no++] = i;
    }
    for (size_t i = 0; i < ns; i++) all_s[i] = i;
    float *t1 = malloc(4 * n), *t16 = malloc(4 * n), *s1 = malloc(4 * ns), *s16 = malloc(4 * ns);
    struct { const char *name; const float *r; const size_t *idx; size_t n; int shadow; float *a, *b; } sets[3] = {
        {"camera", rays, cam, nc, 0, t1, t16},
        {"other closest", rays, other, no, 0, t1, t16},
        {"shadow", srays, all_s, ns, 1, s1, s16}};
    for (int run = 0; run < RUNS; run++) {
        for (int k = 0; k < 3; k++) {
            const float *r = sets[k].r;
            const size_t *idx = sets[k].idx;
            size_t m = sets[k].n;
            double one = trace_subset(top, r, idx, m, sets[k].shadow, 1, 0, sets[k].a);
            double secs[2];
            size_t same = 0;
            for (int coherent = 0; coherent < 2; coherent++) {
                secs[coherent] = trace_subset(top, r, idx, m, sets[k].shadow, 16, coherent, sets[k].b);
                for (size_t i = 0; i < m; i++) {
                    float x = sets[k].a[idx[i]], y = sets[k].b[idx[i]];
                    same += x == y || (isfinite(x) && fabs(x - y) <= 1e-5 * fabs(x));
                }
            }
            printf("embree packets run %d %s: %zu rays, one at a time %.3f Mrays/s, packets of 16 "
                   "%.3f Mrays/s (%.3fx) incoherent, %.3f Mrays/s (%.3fx) coherent, "
                   "same answers %.4f%%\n",
                   run, sets[k].name, m, m / 1e6 / one, m / 1e6 / secs[0], one / secs[0],
                   m / 1e6 / secs[1], one / secs[1], 100.0 * same / (2.0 * m));
            fflush(stdout);
        }
    }
    free(rays); free(srays); free(cam); free(other); free(all_s);
    free(t1); free(t16); free(s1); free(s16);
}

/* The path tracer's rays from the render bench's dump (SYLVA_RENDER_DUMP):
 * closest-hit and shadow rays in the order traced, each set timed as one
 * batch per run (RUNS runs, each printed), checked against Sylva's hits. */
static void trace_pt(const char *dir, RTCScene top) {
    const char *kinds[2] = {"closest", "shadow"};
    for (int run = 0; run < RUNS; run++) {
        for (int k = 0; k < 2; k++) {
            char rname[64], hname[64], name[4096];
            snprintf(rname, sizeof rname, "pt_%s.bin", kinds[k]);
            snprintf(hname, sizeof hname, "sylva_pt_%s.bin", kinds[k]);
            float *rays, *ours;
            size_t n = read_rays(dir, rname, hname, 8, &rays, &ours);
            float *t = malloc(4 * n);
            double secs = trace(top, rays, t, n, 1, k);
            size_t agree = 0;
            for (size_t i = 0; i < n; i++) {
                if (k == 1) {
                    agree += t[i] == ours[i];
                } else if (isfinite(t[i]) && isfinite(ours[i])) {
                    /* plus 2e-4 m: about 6 f32 steps of coordinates near 500 m */
                    agree += fabs((double)t[i] - ours[i]) <=
                             1e-3 * fmax(fabs(t[i]), fabs(ours[i])) + 2e-4;
                } else {
                    agree += isfinite(t[i]) == isfinite(ours[i]);
                }
            }
            if (run == 0) { /* Embree's answers beside Sylva's, for a closer look */
                snprintf(name, sizeof name, "%s/embree_pt_%s.bin", dir, kinds[k]);
                FILE *f = fopen(name, "wb");
                if (!f || fwrite(t, 4, n, f) != n || fclose(f)) die("cannot write", name);
            }
            printf("embree pt %s run %d: %.3f Mrays/s (%.3f s, %d threads), %zu rays, agree with "
                   "Sylva %.4f%%\n",
                   kinds[k], run, n / 1e6 / secs, secs, THREADS, n, 100.0 * agree / n);
            fflush(stdout);
            free(t);
            free(rays);
            free(ours);
        }
    }
}
