//! `tetralod view`: the interactive viewer (window, controls, HUD), and its
//! windowless twin that runs a script of user actions and writes frames.
//!
//! Refinement runs on its own thread ([`worker`]); the render thread draws
//! whatever mesh is newest with the current camera, so the frame rate stays
//! smooth while refinement catches up.

pub mod hud;
pub mod script;
pub mod state;
pub mod window;
pub mod worker;
