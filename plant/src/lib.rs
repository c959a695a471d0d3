//! The physical world of a mission, and its clock.
//!
//! [`world::World`] is the physics and nothing else: every UAV body is a 2-D double integrator
//! (paper eq. 1) driven by its held command times its actuator effectiveness plus the
//! disturbance `kappa_i theta_i(t)`, the target follows `x0' = A x0 + B kappa0 theta0(t)`, and
//! the radio says which links exist at time t. Each tick it tells every UAV only what its own
//! sensors and radio would. [`runtime`] runs that world as the lockstep plant process over
//! iceoryx2.

pub mod record;
pub mod runtime;
pub mod world;
