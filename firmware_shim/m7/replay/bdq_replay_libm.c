/*
 * bdq_replay_libm.c -- one portable implementation of the transcendental functions the
 * controller calls every tick (atan2, and sin/cos of the yaw setpoint), in float and
 * double, for the "identity" replay: the same source is linked into the emulated-M7 build
 * and into the host build, so the outputs of the two can be compared bit for bit.
 *
 * Why: the generated C is plain IEEE arithmetic (bit-identical on the M7's FPv5 and x86-64
 * SSE with -ffp-contract=off), but newlib's atan2f/atan2 (fdlibm, built with FMA
 * contraction) and glibc's differ in the last bit on some arguments, and one differing bit
 * changes the closed-loop trajectory from then on. The instruction counts are taken from the
 * normal build, with newlib's own libm, which is what PX4 links; this file is never flown.
 *
 * Written for this harness (not derived from a libm): argument reduction to |t| <= 1/4
 * (atan) or |r| <= pi/4 (sin, cos) and Taylor polynomials evaluated in double; the float
 * functions are the double ones rounded. Accuracy ~1 ulp of double (|x| < 1e6 for sin, cos);
 * all that matters here is that both builds compute the same bits.
 *
 * The functions are defined under their libm names: the linker takes these instead of the
 * library's (static newlib on the target; the executable's definition on the host).
 * sincos/sincosf are defined too, because gcc may merge sin(x) and cos(x) into sincos.
 */
#include <math.h>

#define BDQ_LM_PI_HI 0x1.921fb54442d18p+1
#define BDQ_LM_PI_LO 0x1.1a62633145c07p-53
#define BDQ_LM_PIO2_HI 0x1.921fb54442d18p+0
#define BDQ_LM_PIO2_LO 0x1.1a62633145c07p-54
#define BDQ_LM_PIO4_HI 0x1.921fb54442d18p-1
#define BDQ_LM_PIO4_LO 0x1.1a62633145c07p-55
#define BDQ_LM_3PIO4 0x1.2d97c7f3321d2p+1
#define BDQ_LM_ATAN_HALF_HI 0x1.dac670561bb4fp-2
#define BDQ_LM_ATAN_HALF_LO 0x1.a2b7f222f65e2p-56
#define BDQ_LM_2_OVER_PI 0x1.45f306dc9c883p-1
/* pi/2 in three parts of 33 significant bits (the products with a reduction count below
 * 2^20 are exact) */
#define BDQ_LM_PIO2_1 0x1.921fb54400000p+0
#define BDQ_LM_PIO2_2 0x1.0b4611a600000p-34
#define BDQ_LM_PIO2_3 0x1.3198a2e037073p-69

double atan2(double y, double x);
float atan2f(float y, float x);
double sin(double x);
double cos(double x);
float sinf(float x);
float cosf(float x);
void sincos(double x, double *s, double *c);
void sincosf(float x, float *s, float *c);

/* atan(t) for |t| <= 1/4: t + t * sum_{k=1..13} (-1)^k t^(2k) / (2k+1) */
static double bdq_lm_atan_kernel(double t)
{
    static const double c[14] = {
        0.0, -1.0 / 3.0, 1.0 / 5.0, -1.0 / 7.0, 1.0 / 9.0, -1.0 / 11.0, 1.0 / 13.0, -1.0 / 15.0,
        1.0 / 17.0, -1.0 / 19.0, 1.0 / 21.0, -1.0 / 23.0, 1.0 / 25.0, -1.0 / 27.0,
    };
    const double t2 = t * t;
    double p = 0.0;
    int k;
    for (k = 13; k >= 1; --k) {
        p = t2 * (c[k] + p);
    }
    return t + t * p;
}

/* atan(z) for 0 <= z <= 1 */
static double bdq_lm_atan01(double z)
{
    if (z <= 0.25) {
        return bdq_lm_atan_kernel(z);
    }
    if (z < 0.75) {
        return BDQ_LM_ATAN_HALF_HI + (bdq_lm_atan_kernel((z - 0.5) / (1.0 + 0.5 * z)) + BDQ_LM_ATAN_HALF_LO);
    }
    return BDQ_LM_PIO4_HI + (bdq_lm_atan_kernel((z - 1.0) / (z + 1.0)) + BDQ_LM_PIO4_LO);
}

/* atan(z) for z >= 0 (z may be +inf) */
static double bdq_lm_atan_pos(double z)
{
    if (z > 1.0) {
        return BDQ_LM_PIO2_HI - (bdq_lm_atan01(1.0 / z) - BDQ_LM_PIO2_LO);
    }
    return bdq_lm_atan01(z);
}

double atan2(double y, double x)
{
    double ay, ax, r;
    if (isnan(x) || isnan(y)) {
        return x + y;
    }
    ay = fabs(y);
    ax = fabs(x);
    if (!(ay > 0.0)) {
        r = signbit(x) ? BDQ_LM_PI_HI : 0.0;
    } else if (isinf(ax) && isinf(ay)) {
        r = signbit(x) ? BDQ_LM_3PIO4 : BDQ_LM_PIO4_HI;
    } else if (!(ax > 0.0) || isinf(ay)) {
        r = BDQ_LM_PIO2_HI;
    } else if (isinf(ax)) {
        r = signbit(x) ? BDQ_LM_PI_HI : 0.0;
    } else {
        r = bdq_lm_atan_pos(ay / ax);
        if (signbit(x)) {
            r = BDQ_LM_PI_HI - (r - BDQ_LM_PI_LO);
        }
    }
    return signbit(y) ? -r : r;
}

float atan2f(float y, float x)
{
    return (float)atan2((double)y, (double)x);
}

/* sin and cos of |r| <= ~pi/4 */
static double bdq_lm_sin_kernel(double r)
{
    static const double c[9] = { /* (-1)^k / (2k+1)!, k = 1..9 */
        -0x1.5555555555555p-3, 0x1.1111111111111p-7, -0x1.a01a01a01a01ap-13, 0x1.71de3a556c734p-19,
        -0x1.ae64567f544e4p-26, 0x1.6124613a86d09p-33, -0x1.ae7f3e733b81fp-41, 0x1.952c77030ad4ap-49,
        -0x1.2f49b46814157p-57,
    };
    const double r2 = r * r;
    double p = 0.0;
    int k;
    for (k = 8; k >= 0; --k) {
        p = r2 * (c[k] + p);
    }
    return r + r * p;
}

static double bdq_lm_cos_kernel(double r)
{
    static const double c[10] = { /* (-1)^k / (2k)!, k = 1..10 */
        -0x1.0000000000000p-1, 0x1.5555555555555p-5, -0x1.6c16c16c16c17p-10, 0x1.a01a01a01a01ap-16,
        -0x1.27e4fb7789f5cp-22, 0x1.1eed8eff8d898p-29, -0x1.93974a8c07c9dp-37, 0x1.ae7f3e733b81fp-45,
        -0x1.6827863b97d97p-53, 0x1.e542ba4020225p-62,
    };
    const double r2 = r * r;
    double p = 0.0;
    int k;
    for (k = 9; k >= 0; --k) {
        p = r2 * (c[k] + p);
    }
    return 1.0 + p;
}

void sincos(double x, double *s, double *c)
{
    double fn, q, r, sr, cr;
    if (isnan(x) || isinf(x)) {
        *s = *c = x - x; /* NaN */
        return;
    }
    fn = floor(x * BDQ_LM_2_OVER_PI + 0.5); /* floor is exact in every libm */
    q = fn - 4.0 * floor(0.25 * fn);        /* quadrant, 0..3 */
    r = ((x - fn * BDQ_LM_PIO2_1) - fn * BDQ_LM_PIO2_2) - fn * BDQ_LM_PIO2_3;
    sr = bdq_lm_sin_kernel(r);
    cr = bdq_lm_cos_kernel(r);
    switch ((int)q) {
    case 0:
        *s = sr;
        *c = cr;
        break;
    case 1:
        *s = cr;
        *c = -sr;
        break;
    case 2:
        *s = -sr;
        *c = -cr;
        break;
    default:
        *s = -cr;
        *c = sr;
        break;
    }
}

double sin(double x)
{
    double s, c;
    sincos(x, &s, &c);
    return s;
}

double cos(double x)
{
    double s, c;
    sincos(x, &s, &c);
    return c;
}

void sincosf(float x, float *s, float *c)
{
    double sd, cd;
    sincos((double)x, &sd, &cd);
    *s = (float)sd;
    *c = (float)cd;
}

float sinf(float x)
{
    return (float)sin((double)x);
}

float cosf(float x)
{
    return (float)cos((double)x);
}
