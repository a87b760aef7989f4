# Viewing conditions of a lab, for `flock bench markers` and the detector tests (flocking_core/vision/conditions.py).
# Levels are grey levels (0-255) before `light` scales them; fractions are of the floor's own level.
conditions:
  default: {}                      # the lab camera of docs/TRACKER.md: 4.5 m, 3 deg, k1 -0.1, gradient, noise 3
  dim_uneven:                      # a dim lab: markers 55-90, floor 8-18; a gradient, lamps, slow swells, colour sensor
    render: {light: 0.45, lighting: 0.35, light_spots: 3, spot_gain: 0.8, light_change: 0.25, light_period_s: 7.0,
             bayer: true, noise_sigma: 1.5, shot_noise: 0.25}
  tilted_wide_lens:                # another camera: 3.2 m up, tilted 15 deg, a strong barrel lens (k2 keeps it monotonic)
    camera: {mount_height: 3.2, tilt_deg: 15.0, k1: -0.2, k2: 0.03, focal_scale: 1.15}
  tiled_scuffed:                   # 30 cm tiles, lighter grout, tiles differing, streaks, stains and strips of tape
    render: {tile_m: 0.3, grout_level: 0.8, tile_jitter: 0.2, scuffs: 80, scuff_level: 0.6}
  strong_blur:                     # a long exposure and a lens slightly out of focus
    render: {exposure_s: 0.06, defocus_px: 1.2}
  jpeg_q50:                        # a network camera streaming JPEG at quality 50
    render: {jpeg_quality: 50}
  arm_crossing:                    # a person's arm (sleeve grey), 0.9 m up, reaching in and sweeping over the robots
    occlusion: {rect: [-0.6, -0.5, -0.48, 2.2], start_s: 1.0, end_s: 12.0, height: 0.9, level: 130, velocity: [0.3, 0.05]}
  worst_case:                      # all of it at once
    camera: {mount_height: 3.2, tilt_deg: 15.0, k1: -0.2, k2: 0.03, focal_scale: 1.15}
    render: {light: 0.45, lighting: 0.35, light_spots: 3, spot_gain: 0.8, light_change: 0.25, light_period_s: 7.0,
             bayer: true, noise_sigma: 1.5, shot_noise: 0.25, tile_m: 0.3, grout_level: 0.8, tile_jitter: 0.2,
             scuffs: 80, scuff_level: 0.6, exposure_s: 0.04, defocus_px: 0.8, jpeg_quality: 60}
    occlusion: {rect: [-0.6, -0.5, -0.48, 2.2], start_s: 1.0, end_s: 12.0, height: 0.9, level: 130, velocity: [0.3, 0.05]}
