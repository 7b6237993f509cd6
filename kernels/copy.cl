/* copy.cl — the memory floor for benchmarks: read `count` floats, write `count` 32-bit words.
 *
 * A height → RGBA8 normal map reads 4 bytes and writes 4 bytes per texel; this kernel moves the
 * same bytes with no arithmetic, so its time is what the memory system alone costs. Each work
 * item moves one VECTOR_WIDTH-wide vector (8 or 16 words, as the host chooses per device:
 * runtime.vector_widths); `vectors` whole vectors are moved.
 */

#if VECTOR_WIDTH == 8
#define COPY_VECTOR(i, source, target) vstore8(as_uint8(vload8(i, source)), i, target)
#elif VECTOR_WIDTH == 16
#define COPY_VECTOR(i, source, target) vstore16(as_uint16(vload16(i, source)), i, target)
#else
#error "VECTOR_WIDTH must be 8 or 16"
#endif

__kernel void copy_words(__global const float *source, __global uint *target, const int vectors)
{
    const int i = get_global_id(0);
    if (i < vectors)
        COPY_VECTOR(i, source, target);
}
