/* The single-state guidance cycle of guidance/scalar_step.py, transliterated to C.
 *
 * Only the benchmark uses it (benchmarks/suite.py compiles it with the machine's cc and
 * runs it beside the Python step): it is the yardstick "the same step compiled", not
 * product code. Line for line the Python `step`; the benchmark checks that both give the
 * same 30 results on the same input before it reports any ratio.
 *
 * Usage: guidance_step CALLS P0 .. P56 S0 .. S13
 * Prints the 30 results of one call (%.17g), then "ns_per_call X" over CALLS calls.
 */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#define NP 57
#define NS 14
#define NR 30
#define X_MAX 1.0e6
#define EXP_CAP 600.0
#define R_MIN 1e-12
#define PI 3.141592653589793
#define TWO_PI (2.0 * PI)

static double pymod(double a, double b) { /* Python's float %: sign of the divisor */
    double m = fmod(a, b);
    if (m != 0.0 && ((m < 0.0) != (b < 0.0))) m += b;
    return m;
}

static double power1(double x, const double *t) {
    double lam = t[0], mu = t[1], layer = t[2], a = t[3], b = t[4];
    double ax = fabs(x);
    if (ax < layer) return x * (a + b * x * x);
    if (ax > X_MAX) ax = X_MAX;
    if (ax > 0.0) {
        double x2 = ax * ax;
        double e = lam * x2 / (1.0 + mu * x2) * log(ax);
        double mag = exp(e < EXP_CAP ? e : EXP_CAP);
        return x > 0.0 ? mag : -mag;
    }
    return 0.0;
}

static void power2(double x, const double *t, double *val, double *slope) {
    double lam = t[0], mu = t[1], layer = t[2], a = t[3], b = t[4];
    double ax = fabs(x), log_ax, mag, x2, d;
    int big;
    if (ax < layer) {
        x2 = x * x;
        *val = x * (a + b * x2);
        *slope = a + 3.0 * b * x2;
        return;
    }
    big = ax >= X_MAX;
    if (ax > X_MAX) ax = X_MAX;
    x2 = ax * ax;
    if (ax > 0.0) {
        double e;
        log_ax = log(ax);
        e = lam * x2 / (1.0 + mu * x2) * log_ax;
        mag = exp(e < EXP_CAP ? e : EXP_CAP);
        *val = x > 0.0 ? mag : -mag;
    } else {
        log_ax = 0.0;
        mag = 1.0;
        *val = 0.0;
    }
    if (big) {
        *slope = 0.0;
        return;
    }
    d = 1.0 + mu * x2;
    *slope = lam * (mag * ax) * (2.0 * log_ax + 1.0 + mu * x2) / (d * d);
}

static double sgn(double x) { return x > 0.0 ? 1.0 : (x < 0.0 ? -1.0 : 0.0); }

static void step(const double *P, const double *S, double *o) {
    double kind = P[0], law = P[1], scheme = P[2], uses_bias = P[3];
    double beta1 = P[4], beta2 = P[5], beta3 = P[6], K1 = P[7], K2 = P[8], K3 = P[9];
    double K4 = P[10], K5 = P[11];
    const double *t1 = P + 12, *t2 = P + 17, *t3 = P + 22, *t4 = P + 27, *t5 = P + 32;
    const double *t6 = P + 37, *t7 = P + 42;
    double a_u_max = P[47], alpha_max = P[48], omega_max = P[49], v_u_max = P[50];
    double L = P[51], sigma = P[52], xi_d = P[53], a_p_max = P[54], dt = P[55], ki = P[56];
    double xa = S[0], ya = S[1], vxa = S[2], vya = S[3], xb = S[4], yb = S[5];
    double vxb = S[6], vyb = S[7], xp = S[8], yp = S[9], vxp = S[10], vyp = S[11];
    double theta_d = S[12], bias = S[13];

    double dx = xa - xb, dy = ya - yb;
    double length = hypot(dx, dy);
    double xi = atan2(dy, dx);
    double omega = (dx * (vya - vyb) - dy * (vxa - vxb)) / (length * length);
    double k = 1.0 - sigma;
    double xu = k * xa + sigma * xb, yu = k * ya + sigma * yb;
    double vxu = k * vxa + sigma * vxb, vyu = k * vya + sigma * vyb;

    double ex = xp - xu, ey = yp - yu, dvx = vxp - vxu, dvy = vyp - vyu;
    double r = hypot(ex, ey);
    double rs = r > R_MIN ? r : R_MIN;
    double theta = atan2(ey, ex);
    double r_dot = (ex * dvx + ey * dvy) / rs;
    double td = (ex * dvy - ey * dvx) / (rs * rs);
    double rho = pymod(theta - theta_d + PI, TWO_PI) - PI;
    double s1, s_los, a_ur, a_ut;

    if (law == 0.0) {
        double sv, ss;
        power2(r, t1, &sv, &ss);
        s1 = r_dot + beta1 * sv;
        if (kind == 0.0) {
            double rv, rsl;
            a_ur = r * td * td + r_dot * (beta1 * ss) + K1 * power1(s1, t2) + 0.0;
            power2(rho, t3, &rv, &rsl);
            s_los = td + beta2 * rv;
            a_ut = -2.0 * r_dot * td + r * (beta2 * rsl) * td;
            a_ut += K2 * r * power1(s_los, t4);
        } else {
            a_ur = r * td * td + r_dot * (beta1 * ss) + K3 * power1(s1, t2) + bias;
            s_los = td;
            a_ut = -2.0 * r_dot * td + K4 * r * power1(td, t5);
        }
    } else {
        double c1 = t1[0], kk1 = t1[1], q1 = t1[2], c2 = t1[3], kk2 = t1[4], q2 = t2[0];
        s1 = r_dot + c1 * r;
        a_ur = r * td * td + c1 * r_dot + (kk1 * sgn(s1) + q1 * s1);
        if (kind == 0.0) {
            s_los = td + c2 * rho;
            a_ut = -2.0 * r_dot * td + c2 * r * td + r * (kk2 * sgn(s_los) + q2 * s_los);
        } else {
            s_los = td;
            a_ut = -2.0 * r_dot * td + r * (kk2 * sgn(td) + q2 * td);
        }
    }

    double a_r, a_t;
    int lim_r, lim_t;
    if (scheme == 0.0) {
        double room2, room;
        a_r = a_ur < -a_u_max ? -a_u_max : (a_ur > a_u_max ? a_u_max : a_ur);
        room2 = a_u_max * a_u_max - a_r * a_r;
        room = sqrt(room2 > 0.0 ? room2 : 0.0);
        a_t = a_ut < -room ? -room : (a_ut > room ? room : a_ut);
        lim_r = a_r != a_ur;
        lim_t = a_t != a_ut;
    } else {
        double norm = hypot(a_ur, a_ut);
        double scale = norm > a_u_max ? a_u_max / (norm > 1e-300 ? norm : 1e-300) : 1.0;
        a_r = a_ur * scale;
        a_t = a_ut * scale;
        lim_r = lim_t = scale < 1.0;
    }
    double c = cos(theta), s = sin(theta);
    double ax_cmd = c * a_ur - s * a_ut, ay_cmd = s * a_ur + c * a_ut;
    double ax_l = c * a_r - s * a_t, ay_l = s * a_r + c * a_t;

    double speed = hypot(vxu, vyu);
    double inv = speed > 0.0 ? 1.0 / (speed > 1e-300 ? speed : 1e-300) : 0.0;
    double ux = vxu * inv, uy = vyu * inv;
    double a_par = ax_l * ux + ay_l * uy;
    double allowed = (v_u_max - speed) / dt;
    if (allowed < 0.0) allowed = 0.0;
    double excess = a_par > allowed ? a_par - allowed : 0.0;
    double vx1 = vxu + (ax_l - excess * ux) * dt;
    double vy1 = vyu + (ay_l - excess * uy) * dt;
    double s_next = hypot(vx1, vy1);
    double cap = speed > v_u_max ? speed : v_u_max;
    int over = s_next > cap;
    if (over) {
        double kk = cap / (s_next > 1e-300 ? s_next : 1e-300);
        vx1 *= kk;
        vy1 *= kk;
    }
    int lim_v = over || excess > 0.0;
    double ax = lim_v ? (vx1 - vxu) / dt : ax_l;
    double ay = lim_v ? (vy1 - vyu) / dt : ay_l;

    double e_xi = pymod(xi - xi_d + PI, TWO_PI) - PI;
    double xv, xs;
    power2(e_xi, t6, &xv, &xs);
    double s_xi = omega + beta3 * xv;
    double alpha_cmd = -(beta3 * xs) * omega - K5 * power1(s_xi, t7);
    double alpha_l = alpha_cmd < -alpha_max ? -alpha_max
                                            : (alpha_cmd > alpha_max ? alpha_max : alpha_cmd);
    double w_next = omega + alpha_l * dt;
    double w_c = w_next < -omega_max ? -omega_max : (w_next > omega_max ? omega_max : w_next);
    int lim_w = w_c != w_next;
    double alpha = lim_w ? (w_c - omega) / dt : alpha_l;

    double cx = cos(xi), sx = sin(xi), om2 = omega * omega;
    double la = sigma * L, lb = (1.0 - sigma) * L;
    double bias_next = 0.0;
    if (uses_bias != 0.0) {
        double a_r_along = c * ax + s * ay;
        int frozen = fabs(a_r_along - a_ur) > 1e-9 && s1 * a_ur > 0.0;
        double nb = bias + (frozen ? 0.0 : ki * s1 * dt);
        bias_next = nb < -a_p_max ? -a_p_max : (nb > a_p_max ? a_p_max : nb);
    }
    double res[NR] = {
        r, theta, r_dot, td, rho, s1, s_los, s_xi, e_xi,
        a_ur, a_ut, ax_cmd, ay_cmd, ax, ay, alpha_cmd, alpha,
        vx1, vy1, w_c,
        ax - alpha * la * sx - om2 * la * cx,
        ay + alpha * la * cx - om2 * la * sx,
        ax + alpha * lb * sx + om2 * lb * cx,
        ay - alpha * lb * cx + om2 * lb * sx,
        bias_next, lim_r, lim_t, lim_v, alpha_l != alpha_cmd, lim_w,
    };
    for (int i = 0; i < NR; i++) o[i] = res[i];
}

int main(int argc, char **argv) {
    double P[NP], S[NS], o[NR], sum = 0.0;
    long calls;
    struct timespec t0, t1;
    if (argc != 2 + NP + NS) {
        fprintf(stderr, "usage: %s CALLS P0..P%d S0..S%d\n", argv[0], NP - 1, NS - 1);
        return 2;
    }
    calls = atol(argv[1]);
    for (int i = 0; i < NP; i++) P[i] = strtod(argv[2 + i], NULL);
    for (int i = 0; i < NS; i++) S[i] = strtod(argv[2 + NP + i], NULL);
    step(P, S, o);
    for (int i = 0; i < NR; i++) printf("%.17g\n", o[i]);
    double xp = S[8];
    for (long i = 0; i < calls / 10; i++) { /* warm-up */
        S[8] = xp + 1e-9 * (double)(i & 1023);
        step(P, S, o);
        sum += o[20];
    }
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t0);
    for (long i = 0; i < calls; i++) { /* the platform moves a little: nothing is hoisted */
        S[8] = xp + 1e-9 * (double)(i & 1023);
        step(P, S, o);
        sum += o[20];
    }
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t1);
    double ns = (double)(t1.tv_sec - t0.tv_sec) * 1e9 + (double)(t1.tv_nsec - t0.tv_nsec);
    printf("ns_per_call %.6g\n", ns / (double)calls);
    fprintf(stderr, "checksum %.6g\n", sum);
    return 0;
}
