/* png.cl — the PNG Paeth filter (PNG specification, 3rd edition, section 9 "Filtering").
 *
 * A PNG scanline is the row's samples as bytes, big-endian for 16-bit samples; bpp is the bytes
 * per complete pixel (channels × bytes per sample, at least 1). For byte x of a scanline:
 *
 *   a = the byte bpp to the left (0 for x < bpp), b = the byte above (0 on the image's first
 *   row), c = the byte above and bpp to the left (0 where either is missing);
 *   p = a + b − c, pa = |p − a| = |b − c|, pb = |p − b| = |a − c|, pc = |p − c| = |a + b − 2c|;
 *   predictor = a if pa ≤ pb and pa ≤ pc, else b if pb ≤ pc, else c (the order breaks ties);
 *   filtered[x] = (raw[x] − predictor) mod 256.
 *
 * Every filtered byte depends on raw bytes only (left, up, up-left), never on other filtered
 * bytes, so each one is computed on its own. A filtered line is the filter-type byte 4 (Paeth)
 * followed by the row's filtered bytes: `filtered` is `rows` lines of 1 + row_bytes bytes.
 *
 * The band of `rows` raw rows starts at `raw`; `previous` is the row above the band's first
 * (the last row of the band before), used when `has_previous` is 1; on the image's first row it
 * is 0 and b = c = 0 there, so Paeth reduces to Sub.
 *
 * Byte order: with -DSWAP_SAMPLE_BYTES the raw samples are 16-bit little-endian (the host's
 * uint16), and file byte x of a row is raw byte x ^ 1 (the other byte of its sample; bpp is
 * even, so a, b, c map the same way). Without it the raw bytes are already in file order
 * (8-bit samples, or 16-bit big-endian arrays).
 *
 * Defines: BPP (bytes per pixel, 1 to 8). Work item (x, y) filters bytes 16x .. 16x + 15 of row
 * y as one uchar16 (vload16/vstore16 need only byte alignment); item x = 0, whose bytes have no
 * left neighbour for x < BPP, and the row's last item, which may be short, go byte by byte.
 * Item x = 0 also writes the row's filter-type byte.
 */

#ifndef BPP
#error "define BPP, the bytes per pixel"
#endif

#define PAETH_FILTER_TYPE 4
#define VECTOR_BYTES 16

#ifdef SWAP_SAMPLE_BYTES
#define FILE_BYTE(x) ((x) ^ 1)
/* 16 file-order bytes from 16 raw bytes starting at an even offset: swap each pair. */
#define TO_FILE_ORDER(v) shuffle((v), (uchar16)(1, 0, 3, 2, 5, 4, 7, 6, 9, 8, 11, 10, 13, 12, 15, 14))
#else
#define FILE_BYTE(x) (x)
#define TO_FILE_ORDER(v) (v)
#endif

/* The scalar predictor, as the specification writes it. */
inline int paeth_predictor(int a, int b, int c)
{
    const int pa = abs(b - c);           /* |p − a| */
    const int pb = abs(a - c);           /* |p − b| */
    const int pc = abs(a + b - 2 * c);   /* |p − c| */
    return (pa <= pb && pa <= pc) ? a : (pb <= pc ? b : c);
}

/* The same on 16 bytes at once: the distances in short (|a + b − 2c| reaches 510). */
inline uchar16 paeth_predictor16(uchar16 a, uchar16 b, uchar16 c)
{
    const short16 sa = convert_short16(a), sb = convert_short16(b), sc = convert_short16(c);
    const short16 pa = convert_short16(abs_diff(b, c));
    const short16 pb = convert_short16(abs_diff(a, c));
    const short16 pc = convert_short16(abs(sa + sb - (short16)2 * sc));
    /* select(x, y, m) takes y where m is true (all bits set): a where pa is smallest, else b
     * where pb ≤ pc, else c. */
    const short16 predictor = select(select(sc, sb, pb <= pc), sa, (pa <= pb) & (pa <= pc));
    return convert_uchar16(predictor);
}

__kernel void paeth_filter(__global const uchar *raw, __global const uchar *previous, const int has_previous,
                           const int row_bytes, const int rows, __global uchar *filtered)
{
    const int x0 = get_global_id(0) * VECTOR_BYTES;
    const int y = get_global_id(1);
    if (x0 >= row_bytes || y >= rows)
        return;
    /* size_t offsets: a band may exceed 2^31 bytes even where a row does not. */
    __global const uchar *row = raw + (size_t)y * row_bytes;
    __global const uchar *above = y > 0 ? row - row_bytes : previous;
    const bool has_above = y > 0 || has_previous;
    __global uchar *line = filtered + (size_t)y * (row_bytes + 1) + 1;

    if (x0 > 0 && x0 + VECTOR_BYTES <= row_bytes) {
        /* x0 ≥ 16 > BPP: every byte has its left neighbours. x0 and x0 − BPP are even, so the
         * byte swap of 16-bit samples pairs the same bytes in all four loads. */
        const uchar16 here = TO_FILE_ORDER(vload16(0, row + x0));
        const uchar16 a = TO_FILE_ORDER(vload16(0, row + x0 - BPP));
        uchar16 b = (uchar16)0, c = (uchar16)0;
        if (has_above) {
            b = TO_FILE_ORDER(vload16(0, above + x0));
            c = TO_FILE_ORDER(vload16(0, above + x0 - BPP));
        }
        vstore16(here - paeth_predictor16(a, b, c), 0, line + x0);  /* uchar arithmetic: mod 256 */
        return;
    }
    const int x1 = min(row_bytes, x0 + VECTOR_BYTES);
    for (int x = x0; x < x1; ++x) {
        const int here = row[FILE_BYTE(x)];
        const int a = x >= BPP ? row[FILE_BYTE(x - BPP)] : 0;
        const int b = has_above ? above[FILE_BYTE(x)] : 0;
        const int c = (has_above && x >= BPP) ? above[FILE_BYTE(x - BPP)] : 0;
        line[x] = (uchar)(here - paeth_predictor(a, b, c));
    }
    if (x0 == 0)
        line[-1] = PAETH_FILTER_TYPE;
}
