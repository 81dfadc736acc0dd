//! File formats of gimbal-sysid (to be written).
