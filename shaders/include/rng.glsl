// Seeded hash RNG: PCG hash (Jarzynski & Olano 2020) of pixel, frame and seed.
// Same seed -> same image; each call advances the stream.
uint pcg_hash(uint v) {
    uint state = v * 747796405u + 2891336453u;
    uint word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
    return (word >> 22u) ^ word;
}

struct Rng { uint state; };

Rng rng_init(uvec2 pixel, uint frame, uint seed) {
    return Rng(pcg_hash(pixel.x ^ pcg_hash(pixel.y ^ pcg_hash(frame ^ pcg_hash(seed)))));
}

float rng_next(inout Rng rng) {
    rng.state = pcg_hash(rng.state);
    return float(rng.state >> 8) * (1.0 / 16777216.0);  // [0, 1)
}
