/* Firmware-in-the-loop side of the docs' C code: decodes the frames of the test vector
 * (hex on stdin) as a firmware receives them, prints their fields, then builds the
 * documented command frame (docs/telemetry-format.md, section 7). */
#include <stdio.h>
#include "tlm_encoder.c"
static void hex(const uint8_t *p, size_t n) { for (size_t i = 0; i < n; i++) printf("%02x%s", p[i], (i % 16 == 15 || i == n - 1) ? "\n" : " "); }
int main(void)
{
    static uint8_t rx[1024], body[1024];
    size_t n = 0;
    unsigned v;
    while (scanf("%2x", &v) == 1) {
        if (v != 0) { rx[n++] = (uint8_t)v; continue; }
        long m = tlm_unframe(rx, n, body);
        n = 0;
        tlm_header_t h;
        tlm_sample_t s;
        if (m >= 0 && tlm_parse_header(body, m, &h) == 0) {
            printf("header %u %u %u %s", h.seq, h.t_us, h.control_dt_us, h.firmware);
            for (int i = 0; i < 12; i++) printf(" %.9g", h.k[i]);
            for (int i = 0; i < h.n_params; i++) printf(" %s=%.9g", h.keys[i], h.values[i]);
            printf("\n");
        } else if (m >= 0 && tlm_parse_sample(body, m, &s) == 0) {
            printf("sample %u %u", s.seq, s.t_us);
            for (int i = 0; i < 6; i++) printf(" %d", s.imu[i]);
            printf(" %d %d %.9g\n", (int)s.enc[0], (int)s.enc[1], s.battery_v);
        } else {
            printf("rejected\n");
        }
    }
    tlm_command_t c = {1, 1000000u, 1, TLM_STATUS_ARMED, {750, -1500}, 3000,
                       {12.5f, -0.0872665f, 0.25f, 3.0f, 0.0872665f, -0.125f}};
    uint8_t out[TLM_COMMAND_FRAME_MAX];
    hex(out, tlm_command_frame(&c, out));
    return 0;
}
