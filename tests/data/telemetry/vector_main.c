/* Builds the test vector of docs/telemetry-format.md with the C encoder copied from the docs. */
#include <stdio.h>
#include "tlm_encoder.c"
static void hex(const uint8_t *p, size_t n) { for (size_t i = 0; i < n; i++) printf("%02x%s", p[i], (i % 16 == 15 || i == n - 1) ? "\n" : " "); }
int main(void)
{
    uint8_t out[TLM_HEADER_FRAME_MAX];
    const float k[12] = {-0.5f, -20.0f, -2.5f, 0.0f, 0.0f, 0.0f, 0.0f, 0.0f, 0.0f, -0.25f, -30.0f, -3.0f};
    const char *const keys[2] = {"acc_lsb_g", "gyro_lsb_dps"};
    const float values[2] = {16384.0f, 131.0f};
    size_t n = tlm_header_frame(0, 1000000u, 10000u, "fw-1.0", k, 2, keys, values, out);
    hex(out, n);
    tlm_sample_t s = {1, 1000000u, {-512, 256, 16384, -131, 262, 0}, {1440, -720},
                      {0.25f, -0.5f}, {12.5f, -0.0872665f, 0.25f, 3.0f, 0.0872665f, -0.125f},
                      11.75f, 0, 0};
    n = tlm_sample_frame(&s, out);
    hex(out, n);
    s.seq = 2; s.t_us = 1010000u; s.imu[0] = 0; s.enc[0] = -1; s.tx_drops = 3;
    n = tlm_sample_frame(&s, out);
    hex(out, n);
    return 0;
}
