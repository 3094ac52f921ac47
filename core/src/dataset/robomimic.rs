//! robomimic HDF5: `data/demo_N/{actions, obs/*, next_obs/*, rewards, dones}` and the `env_args`
//! attribute of `data` (robomimic's documented dataset structure), through libhdf5.

use std::path::Path;

use super::ceiling::{SLACK, ceiling, within};
use super::{Camera, DatasetInfo, Format, ImportOptions, ObsKey, Read, check_finite, pick};
use crate::data::{CameraRef, Episode, Origin};
use crate::{Error, Result};

/// robomimic's datasets are recorded at 20 Hz; the file does not say so itself (its `env_args`
/// holds the controller frequency where the writer kept it, and that wins).
const DEFAULT_FPS: f32 = 20.0;

/// An HDF5 error, with the file and the object it was about.
fn h5(file: &Path, what: &str) -> impl FnOnce(hdf5::Error) -> Error {
    move |e| Error::bad_file(file, format!("{what}: {e}"))
}

pub(super) fn read(file: &Path, options: &ImportOptions, progress: &dyn Fn(usize, usize)) -> Result<Read> {
    if !file.is_file() {
        return Err(Error::bad_file(file, "no such file"));
    }
    // The file's structure and the first demo's keys: libhdf5 may need little memory for them
    // (a damaged file made it allocate 4 GB for `env_args`; see `ceiling`).
    let metadata = ceiling(SLACK);
    let h = hdf5::File::open(file).map_err(h5(file, "not a readable HDF5 file"))?;
    let data = h.group("data").map_err(h5(file, "no group 'data' (not a robomimic dataset)"))?;
    let env_args = read_env_args(&data, file)?;
    let fps = env_args
        .as_ref()
        .and_then(|v| v.pointer("/env_kwargs/control_freq"))
        .and_then(serde_json::Value::as_f64)
        .map_or(DEFAULT_FPS, |f| f as f32);
    let fps = super::check_fps(fps, file)?;
    let env_name =
        env_args.as_ref().and_then(|v| v.pointer("/env_name")).and_then(serde_json::Value::as_str).map(str::to_owned);
    let mut demos: Vec<(u64, String)> = data
        .member_names()
        .map_err(h5(file, "data"))?
        .into_iter()
        .filter_map(|n| n.strip_prefix("demo_").and_then(|i| i.parse().ok()).map(|i| (i, n.clone())))
        .collect();
    demos.sort();
    let Some((_, first)) = demos.first() else {
        return Err(Error::bad_file(file, "'data' holds no demo_N group"));
    };
    let first = data.group(first).map_err(h5(file, first))?;
    let (obs_keys, cameras) = choose_keys(&first, file, first.name().as_str(), options)?;
    let action_dim = {
        let what = format!("{}/actions", first.name());
        let ds = first.dataset("actions").map_err(h5(file, &what))?;
        let (steps, dim) = (ds.shape().first().copied().unwrap_or(0), ds.shape().get(1).copied().unwrap_or(1));
        super::check_size(steps, dim, &what, file)?;
        dim
    };
    drop(metadata);
    let mut episodes = Vec::with_capacity(demos.len());
    let mut total = 0;
    for (index, name) in &demos {
        let g = within(SLACK, || data.group(name)).map_err(h5(file, &format!("data/{name}")))?;
        let mut e = read_demo(&g, file, *index, name, &obs_keys, &cameras, action_dim, fps)?;
        if let Some(o) = e.meta.origin.as_mut() {
            // robomimic names the environment, not the task in words: the environment's name.
            o.tasks = env_name.iter().cloned().collect();
        }
        total = super::check_total(total, &e, file)?;
        episodes.push(e);
        progress(episodes.len(), demos.len());
    }
    Ok(Read {
        episodes,
        not_imported: Vec::new(),
        info: DatasetInfo {
            format: Format::Robomimic,
            source: file.display().to_string(),
            obs_keys,
            action_key: "actions".into(),
            action_dim,
            fps,
            cameras: cameras.iter().map(|c| c.0.clone()).collect(),
            last_obs_repeated: false,
            env_args,
            codebase_version: None,
            robot_type: None,
        },
    })
}

/// `data.attrs["env_args"]`, a JSON string, parsed; None where the file has none.
fn read_env_args(data: &hdf5::Group, file: &Path) -> Result<Option<serde_json::Value>> {
    if !data.attr_names().map_err(h5(file, "data"))?.iter().any(|n| n == "env_args") {
        return Ok(None);
    }
    let attr = data.attr("env_args").map_err(h5(file, "data.attrs['env_args']"))?;
    let text = attr
        .read_scalar::<hdf5::types::VarLenUnicode>()
        .map(|s| s.as_str().to_owned())
        .or_else(|_| attr.read_scalar::<hdf5::types::VarLenAscii>().map(|s| s.as_str().to_owned()))
        .map_err(h5(file, "data.attrs['env_args'] is not a string"))?;
    serde_json::from_str(&text)
        .map(Some)
        .map_err(|e| Error::bad_file(file, format!("data.attrs['env_args'] is not JSON: {e}")))
}

/// The low-dim keys (name, width) and the cameras (name, height, width) of the first demo:
/// the ones asked for, or every low-dim key sorted by name and every image key.
fn choose_keys(
    demo: &hdf5::Group,
    file: &Path,
    demo_name: &str,
    options: &ImportOptions,
) -> Result<(Vec<ObsKey>, Vec<Camera>)> {
    let obs = demo.group("obs").map_err(h5(file, &format!("{demo_name}/obs")))?;
    let mut names = obs.member_names().map_err(h5(file, &format!("{demo_name}/obs")))?;
    names.sort();
    let mut low_dim = Vec::new();
    let mut images = Vec::new();
    for n in &names {
        let shape = obs.dataset(n).map_err(h5(file, &format!("{demo_name}/obs/{n}")))?.shape();
        match shape.as_slice() {
            [_] => low_dim.push(ObsKey { name: n.clone(), dim: 1 }),
            [steps, d] => {
                super::check_size(*steps, *d, &format!("{demo_name}/obs/{n}"), file)?;
                low_dim.push(ObsKey { name: n.clone(), dim: *d });
            }
            [_, h, w, 3] => {
                let (h, w) = super::check_frame(*h as u64, *w as u64, n, file)?;
                images.push((n.clone(), h, w));
            }
            _ => {}
        }
    }
    let obs_keys = pick(
        options.obs_keys.as_ref(),
        low_dim,
        |k| k.name.as_str(),
        file,
        |k, known| format!("{demo_name}/obs has no low-dim key '{k}' (low-dim keys: {known})"),
    )?;
    if obs_keys.is_empty() {
        return Err(Error::bad_file(file, format!("{demo_name}/obs holds no low-dim observation")));
    }
    let cameras = pick(
        options.cameras.as_ref(),
        images,
        |c| c.0.as_str(),
        file,
        |c, known| format!("{demo_name}/obs has no camera '{c}' (N x H x W x 3 keys: {known})"),
    )?;
    Ok((obs_keys, cameras))
}

/// A dataset as f32 rows of `dim` values; the error names the key and what is wrong.
fn rows(g: &hdf5::Group, key: &str, file: &Path, what: &str, dim: usize) -> Result<(usize, Vec<f32>)> {
    let ds = within(SLACK, || g.dataset(key)).map_err(h5(file, what))?;
    let shape = ds.shape();
    let (n, d) = match shape.as_slice() {
        [n] => (*n, 1),
        [n, d] => (*n, *d),
        other => return Err(Error::bad_file(file, format!("{what}: shape {other:?}, expected N x {dim}"))),
    };
    super::check_size(n, d, what, file)?;
    // Stored whole (not in compressed chunks), a dataset cannot hold more bytes than the file.
    let declared = (n * d * ds.dtype().map_or(4, |t| t.size())) as u64;
    if !ds.is_chunked() && declared > std::fs::metadata(file).map_or(u64::MAX, |m| m.len()) {
        return Err(Error::bad_file(file, format!("{what}: declares {declared} bytes, more than the file holds")));
    }
    if d != dim {
        return Err(Error::bad_file(file, format!("{what}: {d} values per row, the first demo has {dim}")));
    }
    // The stored bytes, converted to f32 in a buffer of their own, and libhdf5's caches.
    let values = within(declared + (n * d * 4) as u64 + SLACK, || ds.read_raw::<f32>()).map_err(h5(file, what))?;
    check_finite(&values, file, what)?;
    Ok((n, values))
}

#[allow(clippy::too_many_arguments)] // one demo's location, the keys chosen, and the rates
fn read_demo(
    g: &hdf5::Group,
    file: &Path,
    index: u64,
    name: &str,
    obs_keys: &[ObsKey],
    cameras: &[Camera],
    action_dim: usize,
    fps: f32,
) -> Result<Episode> {
    let at = |k: &str| format!("data/{name}/{k}");
    let (len, actions) = rows(g, "actions", file, &at("actions"), action_dim)?;
    if len == 0 {
        return Err(Error::bad_file(file, format!("{}: no steps", at("actions"))));
    }
    let obs_dim: usize = obs_keys.iter().map(|k| k.dim).sum();
    let mut observations = vec![0.0f32; (len + 1) * obs_dim];
    let obs = within(SLACK, || g.group("obs")).map_err(h5(file, &at("obs")))?;
    let next = within(SLACK, || g.group("next_obs")).ok();
    let mut col = 0;
    for k in obs_keys {
        let what = at(&format!("obs/{}", k.name));
        let (n, v) = rows(&obs, &k.name, file, &what, k.dim)?;
        if n != len {
            return Err(Error::bad_file(file, format!("{what}: {n} rows, but {} holds {len} actions", at("actions"))));
        }
        // The final observation: next_obs's last row, or the last obs row where next_obs lacks it.
        let last = match next.as_ref().filter(|g| g.link_exists(&k.name)) {
            Some(ng) => {
                let what = at(&format!("next_obs/{}", k.name));
                let (nn, nv) = rows(ng, &k.name, file, &what, k.dim)?;
                if nn != len {
                    return Err(Error::bad_file(file, format!("{what}: {nn} rows, expected {len}")));
                }
                nv[(len - 1) * k.dim..].to_vec()
            }
            None => v[(len - 1) * k.dim..].to_vec(),
        };
        for t in 0..=len {
            let src = if t < len { &v[t * k.dim..(t + 1) * k.dim] } else { &last[..] };
            observations[t * obs_dim + col..t * obs_dim + col + k.dim].copy_from_slice(src);
        }
        col += k.dim;
    }
    let rewards = if g.link_exists("rewards") {
        let (n, r) = rows(g, "rewards", file, &at("rewards"), 1)?;
        if n != len {
            return Err(Error::bad_file(file, format!("{}: {n} rows, expected {len}", at("rewards"))));
        }
        Some(r)
    } else {
        None
    };
    let mut camera_refs = Vec::new();
    for (cam, h, w) in cameras {
        let what = at(&format!("obs/{cam}"));
        let shape = within(SLACK, || obs.dataset(cam)).map_err(h5(file, &what))?.shape();
        if shape != [len, *h as usize, *w as usize, 3] {
            return Err(Error::bad_file(
                file,
                format!("{what}: shape {shape:?}, expected [{len}, {h}, {w}, 3] (one frame per action)"),
            ));
        }
        camera_refs.push(CameraRef {
            name: cam.clone(),
            file: file.display().to_string(),
            from_timestamp: 0.0,
            width: *w,
            height: *h,
            row: None,
        });
    }
    // robomimic's rewards are the task's sparse success signal.
    let first_success_step = rewards.as_ref().and_then(|r| r.iter().position(|&x| x > 0.0));
    let origin = Origin {
        file: file.display().to_string(),
        episode_index: index,
        key: format!("data/{name}"),
        fps,
        reward_sum: rewards.map(|r| r.iter().sum()),
        cameras: camera_refs,
        tasks: Vec::new(),
    };
    let shape = [len, obs_dim, action_dim];
    Ok(super::imported_episode(name.to_owned(), origin, shape, first_success_step, observations, actions))
}
