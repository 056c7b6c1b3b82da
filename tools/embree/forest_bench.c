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
    const float *rays; /* 6 per ray */
    float *t;
    size_t count;
    atomic_size_t next;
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
            const float *r = j->rays + 6 * i;
            struct RTCRayHit rh;
            rh.ray.org_x = r[0];
            rh.ray.org_y = r[1];
            rh.ray.org_z = r[2];
            rh.ray.dir_x = r[3];
            rh.ray.dir_y = r[4];
            rh.ray.dir_z = r[5];
            rh.ray.tnear = 0.0f;
            rh.ray.tfar = INFINITY;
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

static double trace(RTCScene scene, const float *rays, float *t, size_t count) {
    struct job j = {scene, rays, t, count, 0};
    pthread_t th[MAX_THREADS];
    double t0 = now();
    for (int k = 0; k < THREADS; k++) pthread_create(&th[k], NULL, worker, &j);
    for (int k = 0; k < THREADS; k++) pthread_join(th[k], NULL);
    return now() - t0;
}

static int cmp_double(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

int main(int argc, char **argv) {
    if (argc < 2) die("usage: forest_bench DIR [robust 0|1] [high|medium]", NULL);
    const char *dir = argv[1];
    const char *threads = getenv("FOREST_BENCH_THREADS");
    if (threads && atoi(threads) >= 1 && atoi(threads) <= MAX_THREADS) THREADS = atoi(threads);
    int robust = argc > 2 ? atoi(argv[2]) : 0;
    int top_medium = argc > 3 && strcmp(argv[3], "medium") == 0;

    size_t mlen, ilen;
    uint8_t *mb = read_all(dir, "meshes.bin", &mlen);
    uint8_t *ib = read_all(dir, "instances.bin", &ilen);
    if (ilen % 52) die("instances.bin size is not a multiple of 52 bytes in", dir);
    size_t ninst = ilen / 52;

    long long rss0 = status_bytes("VmRSS");
    /* FOREST_BENCH_ISA (sse4.2, avx, avx2, avx512) caps Embree's kernels;
       unset, Embree picks the best the CPU has (AVX-512 here). */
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

    const char *orders[2] = {"random", "coherent"};
    for (int o = 0; o < 2; o++) {
        char name[64];
        size_t rlen, slen;
        snprintf(name, sizeof name, "rays_%s.bin", orders[o]);
        float *rays = read_all(dir, name, &rlen);
        snprintf(name, sizeof name, "sylva_%s.bin", orders[o]);
        float *ours = read_all(dir, name, &slen);
        size_t n = rlen / 24;
        if (rlen % 24 || slen != 4 * n) die("ray and hit files disagree in", dir);
        float *t = malloc(4 * n);
        double times[RUNS], cpu[RUNS];
        for (int k = 0; k < RUNS; k++) {
            double c0 = cpu_now();
            times[k] = trace(top, rays, t, n);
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
    rtcReleaseScene(top);
    for (uint32_t m = 0; m < nmesh; m++) rtcReleaseScene(proto[m]);
    rtcReleaseDevice(dev);
    free(proto);
    free(mb);
    free(ib);
    return 0;
}
