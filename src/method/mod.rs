//! The light-depth method: the integrator, split by what a path vertex is (synthetic,
//! environment, support), and what it draws on: E0, the support-light tables, support bounces,
//! the surfaces the map's lights lie on and the surface its depths describe where nothing is
//! modelled. `docs/method.md` explains each equation and names
//! the function that computes it.

pub mod depth_surface;
pub mod integrator;
pub mod irradiance;
pub mod map_surfaces;
pub mod support_bounce;
pub mod support_lights;
