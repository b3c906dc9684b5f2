#pragma once
// Hot solver kernels get an AVX2 clone next to the baseline one (the dynamic
// loader picks one per CPU). Both run the same IEEE additions and
// multiplications in the same order (no FMA: -ffp-contract=off, and no
// reassociation: no -ffast-math), so the bits do not depend on the clone.
// The thread sanitizer cannot run ifunc resolvers (see
// runtime/analysis/segmentation.cpp): SR_NO_IFUNC builds keep the baseline.
// clang 14 (the fuzz build) does not resolve calls to target_clones function
// templates ("no matching function"): it builds the baseline code only.
#if defined(SR_NO_IFUNC) || defined(__clang__)
#define SR_SOLVER_CLONES
#else
#define SR_SOLVER_CLONES __attribute__((target_clones("avx2", "default")))
#endif
