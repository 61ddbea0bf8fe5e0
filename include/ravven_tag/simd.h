// Function multi-versioning for the vectorized row kernels of the front end.
//
// RAVVEN_SIMD_CLONES before a function definition makes GCC/Clang emit an x86-64-v4 (AVX-512)
// and an AVX2 clone next to the baseline (SSE2) one and pick between them at load time by the CPU
// (an ifunc resolver). Measured on an AMD EPYC with AVX-512, one thread: the AVX-512 clones took the
// front end from 2.2 to 1.45 ms per 752x480 frame over AVX2 alone (CORDIC 0.91 -> 0.56 ms). x86-64
// only: on ARM (Zynq, Cortex-A9 NEON) and elsewhere it expands to nothing and the one baseline
// build is used. Either way the arithmetic is the same integer code, so every clone gives the
// same bits; only the speed differs.
#pragma once

// -DRAVVEN_NO_SIMD_CLONES turns the clones off (one baseline build): for ThreadSanitizer, whose
// test binaries crash with the ifunc-resolved clones here (test_front_end: SIGSEGV; without the
// clones it runs clean).
#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__)) && !defined(RAVVEN_NO_SIMD_CLONES)
#define RAVVEN_SIMD_CLONES __attribute__((target_clones("arch=x86-64-v4", "avx2", "default")))
#else
#define RAVVEN_SIMD_CLONES
#endif
