//! (placeholder: the in-process virtual Crazyflie link is being written)
