// The ENCODING permutation's names (signal.glsl documents what each one stores).
#define ENCODING_T 0
#define ENCODING_SH 1
#define ENCODING_RGB 2
#ifndef ENCODING
#define ENCODING ENCODING_T
#endif
#define SIGNAL_HAS_COCG (ENCODING != ENCODING_RGB)
#define SIGNAL_IS_DIRECTIONAL (ENCODING != ENCODING_RGB)  // v_I = (v, Y) with |v| <= Y
