//! The orbit camera shared by the 3D views: it circles a target point (z up), pans and zooms.

use serde::{Deserialize, Serialize};

use super::math::{self, Mat4};

/// An orbit camera: the eye sits `distance_m` from `target` at azimuth `yaw_rad` and elevation `pitch_rad`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct OrbitCamera {
    pub target: [f32; 3],
    pub yaw_rad: f32,
    pub pitch_rad: f32,
    pub distance_m: f32,
    pub fov_y_rad: f32,
}

impl Default for OrbitCamera {
    /// Looks at the table from behind the robot (its left is the image's left), slightly above.
    fn default() -> Self {
        Self { target: [0.14, 0.0, 0.86], yaw_rad: 2.8, pitch_rad: 0.7, distance_m: 0.8, fov_y_rad: 0.75 }
    }
}

impl OrbitCamera {
    /// Where the eye is in the world.
    pub fn eye(&self) -> [f32; 3] {
        let (cp, sp) = (self.pitch_rad.cos(), self.pitch_rad.sin());
        let dir = [cp * self.yaw_rad.cos(), cp * self.yaw_rad.sin(), sp];
        math::add(self.target, math::scale(dir, self.distance_m))
    }

    /// World to clip space for an image of `aspect` = width / height.
    pub fn view_proj(&self, aspect: f32) -> Mat4 {
        let view = math::look_at(self.eye(), self.target, [0.0, 0.0, 1.0]);
        let near = (self.distance_m * 0.02).max(0.005);
        // In a view narrower than 4:3, widen the vertical angle so the horizontal one stays.
        let aspect = aspect.max(1e-3);
        let fov_y = if aspect < 4.0 / 3.0 {
            2.0 * ((self.fov_y_rad / 2.0).tan() * (4.0 / 3.0) / aspect).atan()
        } else {
            self.fov_y_rad
        };
        let proj = math::perspective(fov_y, aspect, near, self.distance_m * 20.0 + 5.0);
        math::mat_mul(&proj, &view)
    }

    /// Turns the camera by a mouse drag of `dx, dy` points.
    pub fn orbit(&mut self, dx: f32, dy: f32) {
        self.yaw_rad -= dx * 0.01;
        self.pitch_rad = (self.pitch_rad + dy * 0.01).clamp(-1.5, 1.5);
    }

    /// Moves the target in the image plane by a drag of `dx, dy` points in a view `height_pt` tall.
    pub fn pan(&mut self, dx: f32, dy: f32, height_pt: f32) {
        let eye = self.eye();
        let forward = math::normalize(math::sub(self.target, eye));
        let right = math::normalize(math::cross(forward, [0.0, 0.0, 1.0]));
        let up = math::cross(right, forward);
        let metres_per_pt = 2.0 * self.distance_m * (self.fov_y_rad / 2.0).tan() / height_pt.max(1.0);
        let shift = math::add(math::scale(right, -dx * metres_per_pt), math::scale(up, dy * metres_per_pt));
        self.target = math::add(self.target, shift);
    }

    /// Zooms by a scroll of `delta` points (positive = closer).
    pub fn zoom(&mut self, delta: f32) {
        self.distance_m = (self.distance_m * (-delta * 0.002).exp()).clamp(0.05, 20.0);
    }

    /// Applies the drags and scrolls a 3D view's response received; true if the camera moved.
    pub fn handle_input(&mut self, ui: &egui::Ui, response: &egui::Response) -> bool {
        let before = *self;
        let delta = response.drag_delta();
        let panning = response.dragged_by(egui::PointerButton::Secondary)
            || response.dragged_by(egui::PointerButton::Middle)
            || (response.dragged_by(egui::PointerButton::Primary) && ui.input(|i| i.modifiers.shift));
        if panning {
            self.pan(delta.x, delta.y, response.rect.height());
        } else if response.dragged_by(egui::PointerButton::Primary) {
            self.orbit(delta.x, delta.y);
        }
        if response.hovered() {
            let scroll = ui.input(|i| i.smooth_scroll_delta.y);
            if scroll != 0.0 {
                self.zoom(scroll);
            }
        }
        if response.double_clicked() {
            *self = Self::default();
        }
        *self != before
    }
}

#[cfg(test)]
mod tests {
    use super::OrbitCamera;

    #[test]
    fn zoom_keeps_the_target_and_changes_the_distance() {
        let mut c = OrbitCamera::default();
        let target = c.target;
        c.zoom(100.0);
        assert!(c.distance_m < OrbitCamera::default().distance_m);
        assert!(c.target.iter().zip(target).all(|(a, b)| (a - b).abs() < 1e-9));
    }

    #[test]
    fn pan_moves_the_target_sideways_not_along_the_view() {
        let mut c = OrbitCamera::default();
        let before = c.eye();
        c.pan(100.0, 0.0, 400.0);
        let moved = super::math::sub(c.eye(), before);
        let forward = super::math::sub(c.target, c.eye());
        assert!(super::math::dot(moved, forward).abs() < 1e-4);
        assert!(super::math::dot(moved, moved) > 1e-4);
    }
}
