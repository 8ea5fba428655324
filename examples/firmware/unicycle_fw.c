/* unicycle_fw.c: reference firmware for `twin hil` (docs/hil.md), host-built.
 *
 *     cc -std=c99 -O2 -ffp-contract=off -o unicycle_fw examples/firmware/unicycle_fw.c -lm
 *     twin hil --exec "./unicycle_fw {port}"
 *
 * What the robot's firmware does, in single precision: the level calibration (the IMU
 * averaged on the level jig gives the accelerometer's zero tilt and the gyro's zero-rate
 * offsets), the paper's two-state Kalman filter per tilt axis (angle and gyro bias, the
 * gyro as input with the trapezoid over the period, the accelerometer angle as
 * measurement), the encoder speeds (backward difference and first-order low-pass), and
 * the DLQR u = -K x, clipped to [-1, 1] and sent as integer PWM. Neves & Angelico,
 * "A discrete LQR applied to a self-balancing reaction wheel unicycle", Sec. II and IV.
 *
 * Every gain and filter constant comes from the header the twin sends at start (the
 * keys in docs/hil.md); nothing is copied by hand. The only constant of its own is its
 * PWM full scale, PWM_MAX, which it reports in every command.
 *
 * Protocol: after opening the port it sends 0x00 (ready), then answers every sensor
 * frame with exactly one command frame echoing the frame's seq. Its clock is the t_us of
 * the frames (sim time). When its level calibration is done it also sends a header with
 * its configuration and the calibration (keys cal_roll, cal_pitch, cal_gyro_x,
 * cal_gyro_y), as on the robot, so the journal replays with it. */
#define _DEFAULT_SOURCE /* cfmakeraw */
#include <fcntl.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <termios.h>
#include <unistd.h>

#include "tlm.c"

#define PWM_MAX 3000 /* FTM modulo of a 20 kHz PWM from the K64F's 60 MHz bus clock */
#define RX_MAX 1024  /* longest frame accepted (docs/telemetry-format.md, section 1) */

typedef struct {          /* one tilt axis: x = [angle, bias], P symmetric 2x2 */
    float angle, bias, p00, p01, p11, last_rate;
    int initialized;
} axis_filter_t;

typedef struct {
    int configured;
    float k[12], acc_m[9], gyr_m[9];
    float q_angle, q_bias, r, p0_bias, ts, keep, rad_per_count[2];
    uint32_t control_dt_us;
    long cal_n, hold_n, frames;
    double cal_sum[4];        /* roll, pitch [rad]; gyro x, y [rad/s] */
    float level[2], gyro_off[2];
    axis_filter_t axis[2];
    int have_count;
    int32_t last_count[2];
    float speed[2];
} firmware_t;

static void reset_filters(firmware_t *fw)
{
    for (int a = 0; a < 2; a++) {
        fw->axis[a] = (axis_filter_t){0};
        fw->axis[a].p00 = fw->r;
        fw->axis[a].p11 = fw->p0_bias;
        fw->speed[a] = 0.0f;
    }
    fw->have_count = 0;
}

static int configure(firmware_t *fw, const tlm_header_t *h)
{
    if (tlm_header_param(h, "hil_proto", 0.0f) != 1.0f) return -1;
    static const char *const acc[9] = {"acc_m00", "acc_m01", "acc_m02", "acc_m10", "acc_m11",
                                       "acc_m12", "acc_m20", "acc_m21", "acc_m22"};
    static const char *const gyr[9] = {"gyr_m00", "gyr_m01", "gyr_m02", "gyr_m10", "gyr_m11",
                                       "gyr_m12", "gyr_m20", "gyr_m21", "gyr_m22"};
    for (int i = 0; i < 12; i++) fw->k[i] = h->k[i];
    for (int i = 0; i < 9; i++) {
        fw->acc_m[i] = tlm_header_param(h, acc[i], NAN);
        fw->gyr_m[i] = tlm_header_param(h, gyr[i], NAN);
    }
    fw->q_angle = tlm_header_param(h, "kf_q_angle", NAN);
    fw->q_bias = tlm_header_param(h, "kf_q_bias", NAN);
    fw->r = tlm_header_param(h, "kf_r", NAN);
    fw->p0_bias = tlm_header_param(h, "kf_p0_bias", NAN);
    fw->keep = tlm_header_param(h, "spd_keep", NAN);
    fw->rad_per_count[0] = (float)(2.0 * M_PI / tlm_header_param(h, "enc_cpr_rw", NAN));
    fw->rad_per_count[1] = (float)(2.0 * M_PI / tlm_header_param(h, "enc_cpr_whl", NAN));
    fw->cal_n = lrintf(tlm_header_param(h, "cal_n", 0.0f));
    fw->hold_n = lrintf(tlm_header_param(h, "hold_n", 0.0f));
    fw->ts = (float)(h->control_dt_us * 1e-6);
    fw->control_dt_us = h->control_dt_us;
    float check = fw->q_angle + fw->q_bias + fw->r + fw->p0_bias + fw->keep
                  + fw->rad_per_count[0] + fw->rad_per_count[1];
    for (int i = 0; i < 9; i++) check += fw->acc_m[i] + fw->gyr_m[i];
    if (!isfinite(check)) return -1; /* a key is missing */
    fw->frames = 0;
    for (int i = 0; i < 4; i++) fw->cal_sum[i] = 0.0;
    fw->level[0] = fw->level[1] = fw->gyro_off[0] = fw->gyro_off[1] = 0.0f;
    reset_filters(fw);
    fw->configured = 1;
    return 0;
}

/* Body-frame specific force [m/s^2] and rates [rad/s] from raw counts. */
static void body_si(const firmware_t *fw, const int16_t imu[6], float f[3], float w[3])
{
    for (int i = 0; i < 3; i++) {
        f[i] = 0.0f;
        w[i] = 0.0f;
        for (int j = 0; j < 3; j++) {
            f[i] += fw->acc_m[3 * i + j] * (float)imu[j];
            w[i] += fw->gyr_m[3 * i + j] * (float)imu[3 + j];
        }
    }
}

/* Roll and pitch [rad] of a body at rest from its specific force. */
static void tilt(const float f[3], double *roll, double *pitch)
{
    *roll = atan2((double)f[1], sqrt((double)f[0] * f[0] + (double)f[2] * f[2]));
    *pitch = atan2(-(double)f[0], (double)f[2]);
}

/* One predict-update of an axis: rate [rad/s] measured, angle [rad] from the accelerometer. */
static void axis_step(const firmware_t *fw, axis_filter_t *a, float rate, float meas)
{
    if (!a->initialized) {
        a->angle = meas;
        a->bias = 0.0f;
        a->initialized = 1;
        a->last_rate = rate;
        return;
    }
    float ts = fw->ts, u = 0.5f * (rate + a->last_rate);
    /* x = F x + B u, F = [[1, -ts], [0, 1]], B = [ts, 0] */
    a->angle = a->angle - ts * a->bias + ts * u;
    /* P = F P F' + Q */
    float p00 = a->p00 - ts * a->p01 - ts * (a->p01 - ts * a->p11) + fw->q_angle;
    float p01 = a->p01 - ts * a->p11;
    float p11 = a->p11 + fw->q_bias;
    /* K = P H' / (H P H' + R), H = [1, 0]; x += K y; Joseph form P = (I-KH) P (I-KH)' + K R K' */
    float s = p00 + fw->r, k0 = p00 / s, k1 = p01 / s, y = meas - a->angle;
    a->angle += k0 * y;
    a->bias += k1 * y;
    float i00 = 1.0f - k0, i10 = -k1;
    float q00 = i00 * p00, q01 = i00 * p01, q10 = i10 * p00 + p01, q11 = i10 * p01 + p11;
    a->p00 = q00 * i00 + k0 * fw->r * k0;
    a->p01 = q00 * i10 + q01 + k0 * fw->r * k1;
    a->p11 = q10 * i10 + q11 + k1 * fw->r * k1;
    a->last_rate = rate;
}

/* The estimate x (state order) from one sensor frame; also runs the calibration. */
static int estimate(firmware_t *fw, const tlm_sample_t *s, float x[6])
{
    float f[3], w[3];
    double roll_acc, pitch_acc;
    body_si(fw, s->imu, f, w);
    tilt(f, &roll_acc, &pitch_acc);
    fw->frames++;
    if (fw->frames <= fw->cal_n) { /* on the level jig */
        fw->cal_sum[0] += roll_acc; fw->cal_sum[1] += pitch_acc;
        fw->cal_sum[2] += w[0]; fw->cal_sum[3] += w[1];
        if (fw->frames == fw->cal_n) {
            fw->level[0] = (float)(fw->cal_sum[0] / fw->cal_n);
            fw->level[1] = (float)(fw->cal_sum[1] / fw->cal_n);
            fw->gyro_off[0] = (float)(fw->cal_sum[2] / fw->cal_n);
            fw->gyro_off[1] = (float)(fw->cal_sum[3] / fw->cal_n);
            reset_filters(fw);
        }
        for (int i = 0; i < 6; i++) x[i] = NAN;
        return 0;
    }
    float rate[2] = {(float)((double)w[0] - fw->gyro_off[0]), (float)((double)w[1] - fw->gyro_off[1])};
    float meas[2] = {(float)(roll_acc - fw->level[0]), (float)(pitch_acc - fw->level[1])};
    for (int a = 0; a < 2; a++) axis_step(fw, &fw->axis[a], rate[a], meas[a]);
    for (int e = 0; e < 2; e++) {
        if (fw->have_count) {
            float raw = (float)(s->enc[e] - fw->last_count[e]) * fw->rad_per_count[e] / fw->ts;
            fw->speed[e] = fw->keep * fw->speed[e] + (1.0f - fw->keep) * raw;
        }
        fw->last_count[e] = s->enc[e];
    }
    fw->have_count = 1;
    float roll_rate = rate[0] - fw->axis[0].bias, pitch_rate = rate[1] - fw->axis[1].bias;
    x[0] = fw->speed[0];
    x[1] = fw->axis[0].angle;
    x[2] = roll_rate;
    x[3] = fw->speed[1] + pitch_rate;
    x[4] = fw->axis[1].angle;
    x[5] = pitch_rate;
    return fw->frames > fw->cal_n + fw->hold_n; /* 1: running (armed) */
}

static int write_all(int fd, const uint8_t *p, size_t n)
{
    while (n) {
        ssize_t k = write(fd, p, n);
        if (k < 0) return -1;
        p += k;
        n -= (size_t)k;
    }
    return 0;
}

/* The firmware's own header: its gains and its level calibration. */
static int send_calibration(int fd, const firmware_t *fw, uint32_t t_us, uint32_t *seq)
{
    static const char *const keys[4] = {"cal_roll", "cal_pitch", "cal_gyro_x", "cal_gyro_y"};
    const float values[4] = {fw->level[0], fw->level[1], fw->gyro_off[0], fw->gyro_off[1]};
    uint8_t out[TLM_HEADER_FRAME_MAX];
    size_t n = tlm_header_frame(++*seq, t_us, fw->control_dt_us, "unicycle_fw", fw->k, 4,
                                keys, values, out);
    return write_all(fd, out, n);
}

static int answer(int fd, firmware_t *fw, const tlm_sample_t *s, uint32_t *seq)
{
    tlm_command_t c = {.t_us = s->t_us, .answers = s->seq,
                       .status = TLM_STATUS_CALIBRATING, .pwm_max = PWM_MAX};
    float x[6];
    if (!fw->configured) {
        c.status = TLM_STATUS_FAULT; /* a sensor frame before the header */
        for (int i = 0; i < 6; i++) c.est[i] = NAN;
    } else if (estimate(fw, s, x)) {
        c.status = TLM_STATUS_ARMED;
        for (int r = 0; r < 2; r++) {
            float u = 0.0f;
            for (int j = 0; j < 6; j++) u -= fw->k[6 * r + j] * x[j];
            u = u > 1.0f ? 1.0f : (u < -1.0f ? -1.0f : u);
            c.pwm[r] = (int16_t)lrintf(u * PWM_MAX);
        }
    }
    if (fw->configured) {
        for (int i = 0; i < 6; i++) c.est[i] = x[i];
        /* calibration done: the header first, the answer last (docs/hil.md, rule 2) */
        if (fw->cal_n > 0 && fw->frames == fw->cal_n && send_calibration(fd, fw, s->t_us, seq) < 0)
            return -1;
    }
    c.seq = ++*seq;
    uint8_t out[TLM_COMMAND_FRAME_MAX];
    return write_all(fd, out, tlm_command_frame(&c, out));
}

int main(int argc, char **argv)
{
    if (argc != 2) {
        fprintf(stderr, "usage: %s PORT\n", argv[0]);
        return 2;
    }
    int fd = open(argv[1], O_RDWR | O_NOCTTY);
    if (fd < 0) {
        perror(argv[1]);
        return 2;
    }
    struct termios tio;
    if (tcgetattr(fd, &tio) == 0) {
        cfmakeraw(&tio);
        tcsetattr(fd, TCSANOW, &tio);
    }
    static firmware_t fw;
    static uint8_t rx[RX_MAX], body[RX_MAX];
    size_t n = 0;
    uint32_t seq = 0;
    const uint8_t ready = 0;
    if (write_all(fd, &ready, 1) < 0) return 1;
    for (;;) {
        uint8_t chunk[256];
        ssize_t got = read(fd, chunk, sizeof chunk);
        if (got <= 0) return got == 0 ? 0 : 1;
        for (ssize_t i = 0; i < got; i++) {
            if (chunk[i] != 0) {
                if (n < RX_MAX) rx[n++] = chunk[i];
                continue;
            }
            long m = n ? tlm_unframe(rx, n, body) : -1;
            n = 0;
            if (m < 0) continue; /* idle filler or a damaged frame: wait for the next */
            tlm_header_t h;
            tlm_sample_t s;
            if (tlm_parse_header(body, m, &h) == 0) {
                if (configure(&fw, &h) != 0) fprintf(stderr, "header: missing keys\n");
            } else if (tlm_parse_sample(body, m, &s) == 0) {
                if (answer(fd, &fw, &s, &seq) < 0) return 1;
            }
        }
    }
}
