//! Choosing the ray engine at run time: [`Engine`] holds the backend an [`AccelKind`] names and
//! hands it to code that is generic over [`RayEngine`], so that the integrator is monomorphized
//! per backend (no dynamic dispatch per ray); [`with_engine`] builds one for a single use. The
//! command line, the accuracy ladder, the benches and the tests all choose their engine here.

use super::{AccelError, AccelKind, BvhEngine, EmbreeEngine, MeshInput, RayEngine};

/// Work to run with whichever engine [`with_engine`] builds: a closure generic over the engine
/// type, which Rust closures cannot be.
pub trait EngineFn<R> {
    fn call<E: RayEngine>(self, engine: &E) -> R;
}

/// A built engine of either backend, kept across the frames of a shot.
pub enum Engine {
    Embree(EmbreeEngine),
    Bvh(BvhEngine),
}

impl Engine {
    /// Build the engine `kind` over `inputs` for a shot whose meshes `moving` (ids into
    /// `inputs`) move between frames; none for a still ([`EmbreeEngine::for_shot`],
    /// [`BvhEngine::for_shot`]).
    pub fn build(kind: AccelKind, inputs: &[MeshInput<'_>], moving: &[usize]) -> Result<Engine, AccelError> {
        Ok(match kind {
            AccelKind::Embree => Engine::Embree(EmbreeEngine::for_shot(inputs, Default::default(), moving)?),
            AccelKind::Bvh => Engine::Bvh(BvhEngine::for_shot(inputs, obvhs::BvhBuildParams::medium_build(), moving)?),
        })
    }

    /// Pose the moving meshes as `inputs` (the build's list) holds them now, rebuilding only
    /// what they touch; returns the seconds it took.
    pub fn repose(&mut self, inputs: &[MeshInput<'_>]) -> Result<f64, AccelError> {
        match self {
            Engine::Embree(e) => e.repose(inputs),
            Engine::Bvh(e) => e.repose(inputs),
        }
    }

    /// Run `f` with the engine.
    pub fn run<R>(&self, f: impl EngineFn<R>) -> R {
        match self {
            Engine::Embree(e) => f.call(e),
            Engine::Bvh(e) => f.call(e),
        }
    }
}

/// Build the engine `kind` over `inputs` and run `f` with it.
pub fn with_engine<R>(kind: AccelKind, inputs: &[MeshInput<'_>], f: impl EngineFn<R>) -> Result<R, AccelError> {
    Ok(Engine::build(kind, inputs, &[])?.run(f))
}
