/* Four probes of the host: what its two vCPUs share (docs/performance.md, "Two threads") and
 * what a pass over memory costs by the size it streams (docs/performance.md, "Growth with N").
 *
 *   cc -O2 -pthread benchmarks/host_probes.c -o /tmp/host_probes
 *   /tmp/host_probes pingpong      one cache line bounced between threads pinned to vCPUs 0
 *                                  and 1, 10^6 round trips: the core-to-core latency
 *   /tmp/host_probes barrier W P   two threads, P phases of W iterations of dependent
 *                                  arithmetic each, a spinning barrier after every phase:
 *                                  their time over one thread doing one thread's share
 *                                  without barriers (1.0: barriers and jitter cost nothing)
 *   /tmp/host_probes throughput    16 independent multiply-add chains on one vCPU, then on both
 *                                  at once: ~2x for two cores, ~1x for two hyperthreads of one
 *   /tmp/host_probes stream [MiB ...]
 *                                  one vCPU updating every double of an array in place, over
 *                                  and over, for arrays of 0.25 to 256 MiB (or the sizes given,
 *                                  at most 16): the cost of a kick-drift-like pass by its
 *                                  footprint (ns per 64-byte line read and written back), where
 *                                  the caches end. Build it with -O3 -march=native for this one,
 *                                  or the loop, not the memory, sets the in-cache figures.
 */
#define _GNU_SOURCE
#include <pthread.h>
#include <sched.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

static double now(void) {
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return t.tv_sec + 1e-9 * t.tv_nsec;
}

static void pin(int cpu) {
  cpu_set_t s;
  CPU_ZERO(&s);
  CPU_SET(cpu, &s);
  pthread_setaffinity_np(pthread_self(), sizeof s, &s);
}

#define ROUND_TRIPS 1000000L
static _Atomic long ball __attribute__((aligned(64)));

static void *return_ball(void *arg) {
  (void)arg;
  pin(1);
  for (long i = 0; i < ROUND_TRIPS; i++) {
    while (atomic_load_explicit(&ball, memory_order_acquire) != 2 * i + 1) {}
    atomic_store_explicit(&ball, 2 * i + 2, memory_order_release);
  }
  return NULL;
}

static void pingpong(void) {
  pthread_t t;
  pin(0);
  pthread_create(&t, NULL, return_ball, NULL);
  double t0 = now();
  for (long i = 0; i < ROUND_TRIPS; i++) {
    atomic_store_explicit(&ball, 2 * i + 1, memory_order_release);
    while (atomic_load_explicit(&ball, memory_order_acquire) != 2 * i + 2) {}
  }
  double t1 = now();
  pthread_join(t, NULL);
  printf("cache-line round trip between vCPUs 0 and 1: %.1f ns\n", (t1 - t0) / ROUND_TRIPS * 1e9);
}

static atomic_int arrived, generation;
static long work_per_phase;
static int phases;
static volatile double sink;

static void barrier(void) {
  int g = atomic_load(&generation);
  if (atomic_fetch_add(&arrived, 1) == 1) {
    atomic_store(&arrived, 0);
    atomic_fetch_add(&generation, 1);
  } else {
    while (atomic_load(&generation) == g) {}
  }
}

static double work(long n) {
  double x = 1.0;
  for (long i = 0; i < n; i++) x = x * 1.0000001 + 1e-9;
  return x;
}

static void *phased(void *arg) {
  pin((int)(long)arg);
  double s = 0;
  for (int p = 0; p < phases; p++) {
    s += work(work_per_phase);
    barrier();
  }
  sink = s;
  return NULL;
}

/* Wall time [s] of `f` run at once on vCPU 0 and vCPU 1 (its argument the vCPU). */
static double on_both(void *(*f)(void *)) {
  pthread_t a, b;
  double t0 = now();
  pthread_create(&a, NULL, f, (void *)0L);
  pthread_create(&b, NULL, f, (void *)1L);
  pthread_join(a, NULL);
  pthread_join(b, NULL);
  return now() - t0;
}

static void barriers(void) {
  double t0 = now(), s = 0;
  for (int p = 0; p < phases; p++) s += work(work_per_phase);
  double one = now() - t0;
  sink = s;
  double two = on_both(phased);
  printf("phases of %.0f us: two threads meeting after each take %.3f of one thread's time\n", one / phases * 1e6, two / one);
}

static void *chains(void *arg) {
  pin((int)(long)arg);
  double x[16];
  for (int k = 0; k < 16; k++) x[k] = 1.0 + 1e-3 * k;
  for (long i = 0; i < 200000000 / 16; i++)
    for (int k = 0; k < 16; k++) x[k] = x[k] * 1.0000001 + 1e-9;
  double s = 0;
  for (int k = 0; k < 16; k++) s += x[k];
  sink = s;
  return NULL;
}

static void throughput(void) {
  double t0 = now();
  chains((void *)0L);
  double one = now() - t0;
  double two = on_both(chains);
  printf("independent arithmetic on both vCPUs: %.2fx the throughput of one\n", 2.0 * one / two);
}

/* ns per 64-byte line of an in-place update x = x a + b over `bytes` bytes, the best of
 * five timings of passes totalling ~1 GiB (at least 4 passes): each line is read and
 * written back once per pass. */
static double stream_ns_per_line(size_t bytes) {
  /* Whole lines: aligned_alloc wants a multiple of the alignment. */
  size_t n = (bytes / 64 > 0 ? bytes / 64 : 1) * 8;
  double *x = aligned_alloc(64, n * sizeof(double));
  if (x == NULL) {
    fprintf(stderr, "stream: cannot allocate %zu bytes\n", n * sizeof(double));
    exit(1);
  }
  bytes = n * sizeof(double);
  for (size_t i = 0; i < n; i++) x[i] = 1.0 + 1e-9 * (double)i;
  long passes = (long)((1UL << 30) / bytes);
  if (passes < 4) passes = 4;
  double best = 1e30;
  for (int rep = 0; rep < 5; rep++) {
    double t0 = now();
    for (long p = 0; p < passes; p++)
      for (size_t i = 0; i < n; i++) x[i] = x[i] * 0.9999999 + 1e-12;
    double t = (now() - t0) / ((double)passes * (double)bytes / 64.0);
    if (t < best) best = t;
  }
  double s = 0;
  for (size_t i = 0; i < n; i += 4096) s += x[i];
  sink = s;
  free(x);
  return best * 1e9;
}

/* The footprints `sizes` [MiB] (n of them), or the default ladder when n = 0. */
static void stream(const double *sizes, int n) {
  static const double ladder[] = {0.25, 0.5, 1, 2, 4, 8, 12, 16, 20, 24, 28, 32, 40, 48, 64, 128, 256};
  if (n == 0) {
    sizes = ladder;
    n = (int)(sizeof ladder / sizeof ladder[0]);
  }
  pin(0);
  printf("footprint [MiB]  ns per line  GB/s (read + written)\n");
  for (int k = 0; k < n; k++) {
    double ns = stream_ns_per_line((size_t)(sizes[k] * 1048576.0));
    printf("%15.2f  %11.2f  %6.1f\n", sizes[k], ns, 128.0 / ns);
  }
}

int main(int argc, char **argv) {
  if (argc == 2 && strcmp(argv[1], "pingpong") == 0) {
    pingpong();
  } else if (argc >= 2 && argc <= 18 && strcmp(argv[1], "stream") == 0) {
    double sizes[16];
    for (int k = 2; k < argc; k++) {
      char *end;
      sizes[k - 2] = strtod(argv[k], &end);
      if (*end != '\0' || !(sizes[k - 2] >= 0.01 && sizes[k - 2] <= 65536)) {
        fprintf(stderr, "stream: footprint '%s' is not a size in MiB between 0.01 and 65536\n", argv[k]);
        return 2;
      }
    }
    stream(sizes, argc - 2);
  } else if (argc == 2 && strcmp(argv[1], "throughput") == 0) {
    throughput();
  } else if (argc == 4 && strcmp(argv[1], "barrier") == 0 && (work_per_phase = atol(argv[2])) > 0 && (phases = atoi(argv[3])) > 0) {
    barriers();
  } else {
    fprintf(stderr, "usage: %s pingpong | throughput | stream [MiB ...] | barrier WORK_PER_PHASE PHASES (both > 0)\n", argv[0]);
    return 2;
  }
  return 0;
}
