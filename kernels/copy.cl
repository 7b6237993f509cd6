/* copy.cl — the memory floor for benchmarks: read `count` floats, write `count` 32-bit words.
 *
 * A height → RGBA8 normal map reads 4 bytes and writes 4 bytes per texel; this kernel moves the
 * same bytes with no arithmetic, so its time is what the memory system alone costs. Each work
 * item moves a 16-wide vector; `vectors` whole vectors are moved (the benchmark's sizes are
 * multiples of 16 texels).
 */

__kernel void copy_words(__global const float *source, __global uint *target, const int vectors)
{
    const int i = get_global_id(0);
    if (i < vectors)
        vstore16(as_uint16(vload16(i, source)), i, target);
}
