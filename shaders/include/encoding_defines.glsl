// What the ENCODING permutation implies (signal.glsl documents what each one stores); the
// names ENCODING_T, ENCODING_SH, ENCODING_RGB come from app/shared.py.
#ifndef ENCODING
#define ENCODING ENCODING_T
#endif
#if ENCODING == ENCODING_T || ENCODING == ENCODING_SH
#define SIGNAL_HAS_COCG 1
#define SIGNAL_IS_DIRECTIONAL 1  // v_I = (v, Y) with |v| <= Y
#elif ENCODING == ENCODING_RGB
#define SIGNAL_HAS_COCG 0
#define SIGNAL_IS_DIRECTIONAL 0
#else
#error unknown ENCODING (app/shared.py ENUMS names the values)
#endif
