//! Excitation signals (to be written).
