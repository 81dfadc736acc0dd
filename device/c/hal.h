/* hal.h - the hardware layer of the reference gimbal device: the three functions a
 * firmware team fills in for its electronics. gs_device.c calls them from its play loop,
 * once a sample, in this order: hal_wait_tick, hal_write_dac, hal_read_sensors. */
#ifndef GS_HAL_H
#define GS_HAL_H

/* Sets the DAC (the motor driver's input) to u volts. u is always within the u max and
 * slew max of the device's gs_config (the device checked it when it was uploaded or streamed). */
void hal_write_dac(double u);

/* Reads the recorded channels into values: the gs_config's outputs, then its extras
 * (e.g. values[0] the gyro rate in rad/s, values[1] the angle in rad). */
void hal_read_sensors(double *values);

/* Returns at the next tick of the sample clock (gs_config.sample_rate). A port that sees
 * it woke later than half a period calls gs_note_late_tick() (gs_device.h) first. */
void hal_wait_tick(void);

#endif
