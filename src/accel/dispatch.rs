//! Choosing the ray engine at run time: [`with_engine`] builds the backend an [`AccelKind`]
//! names and hands it to code that is generic over [`RayEngine`], so that the integrator is
//! monomorphized per backend (no dynamic dispatch per ray). The command line, the accuracy
//! ladder, the benches and the tests all choose their engine through it.

use super::{AccelError, AccelKind, BvhEngine, EmbreeEngine, MeshInput, RayEngine};

/// Work to run with whichever engine [`with_engine`] builds: a closure generic over the engine
/// type, which Rust closures cannot be.
pub trait EngineFn<R> {
    fn call<E: RayEngine>(self, engine: &E) -> R;
}

/// Build the engine `kind` over `inputs` and run `f` with it.
pub fn with_engine<R>(kind: AccelKind, inputs: &[MeshInput<'_>], f: impl EngineFn<R>) -> Result<R, AccelError> {
    match kind {
        AccelKind::Embree => Ok(f.call(&EmbreeEngine::new(inputs)?)),
        AccelKind::Bvh => Ok(f.call(&BvhEngine::new(inputs)?)),
    }
}
