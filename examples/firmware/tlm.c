/* tlm.c: telemetry frames for the unicycle firmware (schema version 1): the encoder of
 * header and sample frames, and, for firmware in the loop (docs/hil.md), the decoder of
 * the twin's header and sensor (sample) frames and the encoder of command frames.
 * Copy into the firmware. Plain C99, no allocation, no floating-point maths,
 * byte order written explicitly (works on any CPU). See docs/telemetry-format.md. */
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#define TLM_MSG_HEADER 0x01u
#define TLM_MSG_SAMPLE 0x02u
#define TLM_MSG_COMMAND 0x03u
#define TLM_SCHEMA_VERSION 1u
#define TLM_SAMPLE_BODY 80u                /* incl. CRC */
#define TLM_SAMPLE_FRAME_MAX (TLM_SAMPLE_BODY + 2u) /* + COBS code byte + 0x00 */
#define TLM_HEADER_MAX_PARAMS 32u
#define TLM_HEADER_FRAME_MAX (85u + 16u * TLM_HEADER_MAX_PARAMS + 4u)
#define TLM_COMMAND_BODY 56u               /* incl. CRC */
#define TLM_COMMAND_FRAME_MAX (TLM_COMMAND_BODY + 2u)
#define TLM_STATUS_ARMED 0x1u       /* the duties drive the motors (clear: motors off) */
#define TLM_STATUS_CALIBRATING 0x2u /* boot phase: level calibration or hold */
#define TLM_STATUS_FAULT 0x4u       /* the firmware's own fault: motors off, run ends */

typedef struct {
    uint32_t seq;           /* +1 per frame built (header, sample, dropped) */
    uint32_t t_us;          /* MCU time [us], free-running, wraps */
    int16_t imu[6];         /* raw counts: ax ay az gx gy gz */
    int32_t enc[2];         /* encoder counts: reaction wheel, travel wheel */
    float duty[2];          /* applied duties in [-1, 1]: reaction wheel, travel wheel */
    float est[6];           /* estimate: rw_speed roll roll_rate wheel_speed pitch pitch_rate (SI) */
    float battery_v;        /* [V] */
    uint32_t loop_overruns; /* cumulative */
    uint32_t tx_drops;      /* cumulative frames not sent (TX buffer full) */
} tlm_sample_t;

/* CRC-32/ISO-HDLC (zlib, Ethernet): reflected poly 0xEDB88320, init/xorout 0xFFFFFFFF. */
uint32_t tlm_crc32(const uint8_t *p, size_t n)
{
    uint32_t c = 0xFFFFFFFFu;
    while (n--) {
        c ^= *p++;
        for (int k = 0; k < 8; k++)
            c = (c >> 1) ^ (0xEDB88320u & (0u - (c & 1u)));
    }
    return ~c;
}

/* COBS-encode n bytes of src into dst (room for n + n/254 + 1 bytes); returns the length. */
size_t tlm_cobs_encode(const uint8_t *src, size_t n, uint8_t *dst)
{
    size_t code_at = 0, out = 1;
    uint8_t code = 1;
    for (size_t i = 0; i < n; i++) {
        if (src[i] == 0) {
            dst[code_at] = code;
            code_at = out++;
            code = 1;
        } else {
            dst[out++] = src[i];
            if (++code == 0xFF) {
                dst[code_at] = code;
                code_at = out++;
                code = 1;
            }
        }
    }
    dst[code_at] = code;
    return out;
}

static uint8_t *put_u8(uint8_t *p, uint8_t v) { *p = v; return p + 1; }
static uint8_t *put_u16(uint8_t *p, uint16_t v) { p[0] = (uint8_t)v; p[1] = (uint8_t)(v >> 8); return p + 2; }
static uint8_t *put_u32(uint8_t *p, uint32_t v)
{
    p[0] = (uint8_t)v; p[1] = (uint8_t)(v >> 8); p[2] = (uint8_t)(v >> 16); p[3] = (uint8_t)(v >> 24);
    return p + 4;
}
static uint8_t *put_f32(uint8_t *p, float f) { uint32_t u; memcpy(&u, &f, 4); return put_u32(p, u); }
static uint8_t *put_common(uint8_t *p, uint8_t type, uint32_t seq, uint32_t t_us)
{
    p = put_u8(p, type); p = put_u8(p, TLM_SCHEMA_VERSION); p = put_u16(p, 0);
    p = put_u32(p, seq); return put_u32(p, t_us);
}

/* Append the CRC to body[0..n), COBS-encode it into out and add the 0x00 delimiter.
 * body needs 4 spare bytes after n. Returns the number of bytes to send. */
size_t tlm_frame(uint8_t *body, size_t n, uint8_t *out)
{
    put_u32(body + n, tlm_crc32(body, n));
    size_t m = tlm_cobs_encode(body, n + 4, out);
    out[m++] = 0x00;
    return m;
}

/* One sample frame into out[TLM_SAMPLE_FRAME_MAX]; returns the number of bytes to send. */
size_t tlm_sample_frame(const tlm_sample_t *s, uint8_t *out)
{
    uint8_t body[TLM_SAMPLE_BODY];
    uint8_t *p = put_common(body, TLM_MSG_SAMPLE, s->seq, s->t_us);
    for (int i = 0; i < 6; i++) p = put_u16(p, (uint16_t)s->imu[i]);
    for (int i = 0; i < 2; i++) p = put_u32(p, (uint32_t)s->enc[i]);
    for (int i = 0; i < 2; i++) p = put_f32(p, s->duty[i]);
    for (int i = 0; i < 6; i++) p = put_f32(p, s->est[i]);
    p = put_f32(p, s->battery_v);
    p = put_u32(p, s->loop_overruns);
    p = put_u32(p, s->tx_drops);
    return tlm_frame(body, (size_t)(p - body), out);
}

/* One header frame into out[TLM_HEADER_FRAME_MAX]. firmware: up to 16 chars; k: 2x6
 * row-major (rows duty_rw, duty_wheel; columns in state order); keys: up to 12 chars. */
size_t tlm_header_frame(uint32_t seq, uint32_t t_us, uint32_t control_dt_us,
                        const char *firmware, const float k[12], uint8_t n_params,
                        const char *const keys[], const float values[], uint8_t *out)
{
    uint8_t body[TLM_HEADER_FRAME_MAX];
    uint8_t *p = put_common(body, TLM_MSG_HEADER, seq, t_us);
    p = put_u32(p, control_dt_us);
    memset(p, 0, 16); strncpy((char *)p, firmware, 16); p += 16;
    for (int i = 0; i < 12; i++) p = put_f32(p, k[i]);
    if (n_params > TLM_HEADER_MAX_PARAMS) n_params = TLM_HEADER_MAX_PARAMS;
    p = put_u8(p, n_params);
    for (int i = 0; i < n_params; i++) {
        memset(p, 0, 12); strncpy((char *)p, keys[i], 12); p += 12;
        p = put_f32(p, values[i]);
    }
    return tlm_frame(body, (size_t)(p - body), out);
}

/* ---- firmware in the loop: command frames out, the twin's frames in ---- */

typedef struct {
    uint32_t seq;       /* the firmware's own frame counter */
    uint32_t t_us;      /* the sim time of the answered frame [us] */
    uint32_t answers;   /* seq of the sensor frame answered */
    uint32_t status;    /* TLM_STATUS_* bits */
    int16_t pwm[2];     /* duties in the firmware's units: reaction wheel, travel wheel */
    uint16_t pwm_max;   /* full scale (> 0): duty = pwm / pwm_max */
    float est[6];       /* the firmware's estimate (state order), NaN where none */
} tlm_command_t;

/* One command frame into out[TLM_COMMAND_FRAME_MAX]; returns the number of bytes to send. */
size_t tlm_command_frame(const tlm_command_t *c, uint8_t *out)
{
    uint8_t body[TLM_COMMAND_BODY];
    uint8_t *p = put_common(body, TLM_MSG_COMMAND, c->seq, c->t_us);
    p = put_u32(p, c->answers);
    p = put_u32(p, c->status);
    for (int i = 0; i < 2; i++) p = put_u16(p, (uint16_t)c->pwm[i]);
    p = put_u16(p, c->pwm_max);
    p = put_u16(p, 0);
    for (int i = 0; i < 6; i++) p = put_f32(p, c->est[i]);
    return tlm_frame(body, (size_t)(p - body), out);
}

/* COBS-decode one frame (src[0..n), delimiter removed) into dst (room for n bytes).
 * Returns the decoded length, or -1 if the bytes are not valid COBS. */
long tlm_cobs_decode(const uint8_t *src, size_t n, uint8_t *dst)
{
    size_t i = 0, out = 0;
    while (i < n) {
        uint8_t code = src[i];
        if (code == 0 || i + code > n) return -1;
        for (size_t j = 1; j < code; j++) {
            if (src[i + j] == 0) return -1;
            dst[out++] = src[i + j];
        }
        i += code;
        if (code < 0xFF && i < n) dst[out++] = 0;
    }
    return (long)out;
}

static uint16_t get_u16(const uint8_t *p) { return (uint16_t)(p[0] | (p[1] << 8)); }
static uint32_t get_u32(const uint8_t *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}
static float get_f32(const uint8_t *p) { uint32_t u = get_u32(p); float f; memcpy(&f, &u, 4); return f; }

/* Decode one frame (enc[0..n), delimiter removed) into body (room for n bytes) and check
 * its CRC. Returns the body length without the CRC, or -1 (bad COBS, short, bad CRC). */
long tlm_unframe(const uint8_t *enc, size_t n, uint8_t *body)
{
    long m = tlm_cobs_decode(enc, n, body);
    if (m < 16) return -1;
    if (tlm_crc32(body, (size_t)m - 4) != get_u32(body + m - 4)) return -1;
    return m - 4;
}

/* A sample body (from tlm_unframe, m bytes) into s. Returns 0, or -1 if not a sample v1. */
int tlm_parse_sample(const uint8_t *body, long m, tlm_sample_t *s)
{
    if (m != (long)TLM_SAMPLE_BODY - 4 || body[0] != TLM_MSG_SAMPLE || body[1] != 1) return -1;
    const uint8_t *p = body + 4;
    s->seq = get_u32(p); s->t_us = get_u32(p + 4); p += 8;
    for (int i = 0; i < 6; i++, p += 2) s->imu[i] = (int16_t)get_u16(p);
    for (int i = 0; i < 2; i++, p += 4) s->enc[i] = (int32_t)get_u32(p);
    for (int i = 0; i < 2; i++, p += 4) s->duty[i] = get_f32(p);
    for (int i = 0; i < 6; i++, p += 4) s->est[i] = get_f32(p);
    s->battery_v = get_f32(p);
    s->loop_overruns = get_u32(p + 4);
    s->tx_drops = get_u32(p + 8);
    return 0;
}

typedef struct {
    uint32_t seq, t_us, control_dt_us;
    char firmware[17];      /* NUL-terminated */
    float k[12];            /* 2x6 row-major */
    uint8_t n_params;
    char keys[TLM_HEADER_MAX_PARAMS][13]; /* NUL-terminated */
    float values[TLM_HEADER_MAX_PARAMS];
} tlm_header_t;

/* A header body (from tlm_unframe, m bytes) into h. Returns 0, or -1 if not a header v1. */
int tlm_parse_header(const uint8_t *body, long m, tlm_header_t *h)
{
    if (m < 81 || body[0] != TLM_MSG_HEADER || body[1] != 1) return -1;
    uint8_t n = body[80];
    if (n > TLM_HEADER_MAX_PARAMS || m != 81 + 16 * (long)n) return -1;
    h->seq = get_u32(body + 4); h->t_us = get_u32(body + 8);
    h->control_dt_us = get_u32(body + 12);
    memcpy(h->firmware, body + 16, 16); h->firmware[16] = 0;
    for (int i = 0; i < 12; i++) h->k[i] = get_f32(body + 32 + 4 * i);
    h->n_params = n;
    for (int i = 0; i < n; i++) {
        memcpy(h->keys[i], body + 81 + 16 * i, 12); h->keys[i][12] = 0;
        h->values[i] = get_f32(body + 93 + 16 * i);
    }
    return 0;
}

/* The value of header parameter key, or fallback if the header has none. */
float tlm_header_param(const tlm_header_t *h, const char *key, float fallback)
{
    for (int i = 0; i < h->n_params; i++)
        if (strncmp(h->keys[i], key, 12) == 0) return h->values[i];
    return fallback;
}
