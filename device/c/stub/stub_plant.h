/* stub_plant.h - the stub plant of the POSIX test port: a discrete first-order rate
 * loop and its integral, advanced once a tick with the DAC value held over the period
 *   y(n+1) = A y(n) + B u(n),   angle(n+1) = angle(n) + y(n+1) DT
 * (the Rust test computes the same recursion and compares bit for bit). */
#ifndef GS_STUB_PLANT_H
#define GS_STUB_PLANT_H

#define STUB_FS 2500.0
#define STUB_A 0.995
#define STUB_B 0.02
#define STUB_DT (1.0 / STUB_FS)

#endif
