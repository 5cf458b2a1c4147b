// Image formats of stored T (the document's mediump layout is rgba16f + rg16f).
// T_PRECISION_FP32 = 1 selects rgba32f + rg32f.
#ifndef T_PRECISION_FP32
#define T_PRECISION_FP32 0
#endif
#if T_PRECISION_FP32
#define T_VI_FORMAT rgba32f
#define T_COCG_FORMAT rg32f
#else
#define T_VI_FORMAT rgba16f
#define T_COCG_FORMAT rg16f
#endif
