/* samples.h — where the camera's samples are stored (docs/render.md "Camera"; Camera.rays): the
 * fine grid of samples is (W·n) × (H·n), and sample (i, j) of pixel (col, row), grid point
 * (gx, gy) = (col·n + i, row·n + j), is stored at ((row·W + col)·n + j)·n + i, its pixel's n²
 * samples contiguous. n is the build option SUPERSAMPLE (a constant, so the index arithmetic
 * divides by a constant). raycast.cl (cast_camera writes them) and render.cl (sample_lod reads
 * them) include it.
 */
#ifndef NORMALTOOLS_SAMPLES_H
#define NORMALTOOLS_SAMPLES_H

#ifndef SUPERSAMPLE
#define SUPERSAMPLE 1
#endif

/* The storage index of grid point (gx, gy) of a W = width pixels wide image. */
inline int sample_index(int gx, int gy, int width)
{
    const int n = SUPERSAMPLE;
    return (((gy / n) * width + gx / n) * n + gy % n) * n + gx % n;
}

#endif /* NORMALTOOLS_SAMPLES_H */
