//! The simulated camera: renders the scene's tagged boxes from the camera pose into a bot_core
//! `image_t` (8-bit GRAY, row stride = width), with apprentice-scene's renderer.

use crate::error::SimError;
use crate::sim::Sim;
use apprentice_lcmtypes::bot_core::image_t;
use apprentice_scene::{RenderObject, Renderer, Scene};
use rand::RngCore;

/// A renderer for a scene's camera and `[render]` settings.
pub fn renderer(scene: &Scene) -> Result<Renderer, SimError> {
    Ok(Renderer::new(scene.render_settings())?)
}

/// Render `objects` into an image stamped `utime`.
pub fn render_image(
    renderer: &Renderer,
    objects: &[RenderObject],
    utime: i64,
    rng: &mut dyn RngCore,
) -> Result<image_t, SimError> {
    let img = renderer.render(objects, rng)?;
    let (w, h) = (img.width(), img.height());
    let data = img.into_vec();
    Ok(image_t {
        utime,
        width: w as i32,
        height: h as i32,
        row_stride: w as i32,
        pixelformat: image_t::PIXEL_FORMAT_GRAY,
        size: data.len() as i32,
        data,
        nmetadata: 0,
        metadata: Vec::new(),
    })
}

/// Render the simulation's current view.
pub fn render_sim(
    sim: &Sim,
    renderer: &Renderer,
    rng: &mut dyn RngCore,
) -> Result<image_t, SimError> {
    render_image(renderer, &sim.render_objects(), sim.utime(), rng)
}
