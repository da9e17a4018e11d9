//! `lightdepth export-meshes` (hidden): a scene's meshes in world space as binary PLY, the
//! conductor presets and the default camera, for cross-checks with other renderers.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;

use crate::cli::{Outcome, load_scene};
use crate::output::atomic;

#[derive(Args)]
pub(crate) struct ExportArgs {
    /// The scene file (TOML).
    pub(crate) scene: PathBuf,
    /// Output folder.
    #[arg(short, long)]
    pub(crate) output: PathBuf,
}

pub(crate) fn run(a: ExportArgs) -> Result<Outcome> {
    let scene = load_scene(&a.scene)?;
    std::fs::create_dir_all(&a.output).with_context(|| format!("creating {}", a.output.display()))?;
    for (i, m) in scene.meshes.iter().enumerate() {
        let mut bytes = Vec::new();
        let header = format!(
            "ply\nformat binary_little_endian 1.0\ncomment lightdepth mesh '{}'\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\n{}{}element face {}\nproperty list uchar int vertex_indices\nend_header\n",
            m.name,
            m.positions.len(),
            if m.normals.is_some() { "property float nx\nproperty float ny\nproperty float nz\n" } else { "" },
            // Texture coordinates as lightdepth (and OBJ, Blender) hold them: v up.
            if m.uvs.is_some() { "property float u\nproperty float v\n" } else { "" },
            m.indices.len()
        );
        bytes.extend_from_slice(header.as_bytes());
        for (j, p) in m.positions.iter().enumerate() {
            for v in p.to_array() {
                bytes.extend_from_slice(&v.to_le_bytes());
            }
            if let Some(n) = &m.normals {
                for v in n[j].to_array() {
                    bytes.extend_from_slice(&v.to_le_bytes());
                }
            }
            if let Some(uv) = &m.uvs {
                for v in uv[j].to_array() {
                    bytes.extend_from_slice(&v.to_le_bytes());
                }
            }
        }
        for t in &m.indices {
            bytes.push(3);
            for v in t {
                bytes.extend_from_slice(&(*v as i32).to_le_bytes());
            }
        }
        let path = a.output.join(format!("mesh_{i:03}.ply"));
        atomic::write_atomically(&path, |tmp| std::fs::write(tmp, &bytes).map_err(|e| e.to_string()))?;
    }
    let presets: String = crate::scene::material::ConductorPreset::ALL
        .iter()
        .map(|p| {
            let (e, k) = p.eta_k();
            format!("{} {} {} {} {} {} {}\n", p.name(), e.x, e.y, e.z, k.x, k.y, k.z)
        })
        .collect();
    let path = a.output.join("presets.txt");
    atomic::write_atomically(&path, |tmp| std::fs::write(tmp, presets.as_bytes()).map_err(|e| e.to_string()))?;
    // The default camera as the renderer resolved it (field of view from a focal length, lens
    // radius from an f-number), one `key value…` per line.
    if let Some(c) = scene.cameras.first() {
        use crate::scene::camera::{Camera, FovAxis};
        let v = |v: glam::Vec3| format!("{} {} {}", v.x, v.y, v.z);
        let text = match c.camera {
            Camera::Perspective { position, look_at, up, fov_deg, fov_axis, lens } => {
                let axis = match fov_axis {
                    FovAxis::Vertical => "y",
                    FovAxis::Horizontal => "x",
                    FovAxis::Larger => "larger",
                };
                let lens = lens.map_or(String::new(), |l| {
                    format!("aperture_radius {}\nfocus_distance {}\n", l.radius, l.focus_distance)
                });
                format!(
                    "type perspective\nposition {}\nlook_at {}\nup {}\nfov {fov_deg}\nfov_axis {axis}\n{lens}",
                    v(position),
                    v(look_at),
                    v(up)
                )
            }
            other => format!("type {}\nposition {}\n", other.type_name(), v(other.position())),
        };
        let path = a.output.join("camera.txt");
        atomic::write_atomically(&path, |tmp| std::fs::write(tmp, text.as_bytes()).map_err(|e| e.to_string()))?;
    }
    Ok(Outcome::Done)
}
