"""``mavtool calib-mocap``: camera-in-marker calibration T_M_C from a landmark log (App. A-3)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import click

from mavtool.commands.options import InputPath

#: the plots ``--out DIR`` writes (the floor plot only when there is a floor check)
OUT_FILES = ("calib_mocap_convergence.png", "calib_mocap_floor.png")


@click.command("calib-mocap")
@click.argument("log", type=InputPath(path_type=Path))
@click.option("--image-topic", help="Camera images (default: the log's calibration metadata, else the left infrared topic).")
@click.option("--camera-body", help="Mocap pose topic of the MAV's marker frame M.")
@click.option("--landmark", "landmark_markers", help="Mocap topics of the CENTRE,RIGHT,TOP landmark markers (comma-separated).")
@click.option("--landmark-body", help="Mocap pose topic of a landmark rigid body (instead of --landmark).")
@click.option("--depth-topic", help="Depth topic for the floor check, or 'none'.")
@click.option("--pattern", help="chessboard:COLSxROWS:SQUARE_M or charuco:COLSxROWS:SQUARE_M:MARKER_M[:DICT].")
@click.option("--pattern-in-landmark", "T_L_P", type=InputPath(dir_okay=False), help="YAML/JSON with T_L_P (4x4).")
@click.option("--alpha", type=float, help="Learning factor of the online estimate, in (0, 1].  [default: 0.01]")
@click.option("--config", type=InputPath(dir_okay=False), help="YAML with calibration parameters.")
@click.option("--out", "out_dir", type=click.Path(path_type=Path), help="Folder for the PNG plots.")
@click.option("--json", "json_path", type=click.Path(path_type=Path), help="Write the results as JSON here.")
@click.option("--yaml", "yaml_path", type=click.Path(path_type=Path), help="Write the calibration as YAML here.")
@click.option("--quiet", is_flag=True, help="No progress bar.")
def calib_mocap(log: Path, image_topic: str | None, camera_body: str | None, landmark_markers: str | None,
                landmark_body: str | None, depth_topic: str | None, pattern: str | None, T_L_P: str | None, alpha: float | None,
                config: str | None, out_dir: Path | None, json_path: Path | None, yaml_path: Path | None, quiet: bool) -> None:
    """Estimate T_M_C, the camera in the mocap marker frame, from LOG.

    The camera sees a pattern on a landmark measured by mocap (three markers or a rigid body);
    per frame T_M_C = (T_W_M)^-1 T_W_L T_L_P (T_C_P)^-1. Prints the batch estimate, the
    online estimate (Eq. A-5 on SE(3)) and the floor check (Fig. A-5). Weak results (few
    frames, no floor check) are warned about on stderr and listed under "warnings" in the JSON.
    """
    from mavtool.calib.mocap import CalibMocapParams, read_transform_file
    from mavtool.calib.mocap_calibrate import calibrate_mocap, write_calibration_yaml
    from mavtool.calib.mocap_pattern import PatternSpec
    from mavtool.commands.messages import echo_warnings, write_document
    from mavtool.errors import ParamError, UsageError
    from mavtool.io.output import Output, guard_outputs
    from mavtool.table import render_table

    guard_outputs(
        [log, T_L_P, config],
        [Output("--json", json_path), Output("--yaml", yaml_path), Output("--out", out_dir, kind="dir", names=OUT_FILES)],
    )
    if landmark_markers and landmark_body:
        raise UsageError("give --landmark or --landmark-body, not both")
    markers = None
    if landmark_markers:
        parts = tuple(s.strip() for s in landmark_markers.split(","))
        if len(parts) != 3 or not all(parts):
            raise UsageError(f"--landmark {landmark_markers!r}: needs three comma-separated topics CENTRE,RIGHT,TOP")
        markers = (parts[0], parts[1], parts[2])
    spec = None
    if pattern:
        try:
            spec = PatternSpec.parse(pattern)
        except ParamError as exc:
            raise (exc if exc.key == "pattern" else exc.within(None, f"--pattern {pattern}")) from None
    params = CalibMocapParams.from_yaml(config) if config else CalibMocapParams()
    if alpha is not None:
        params = dataclasses.replace(params, alpha=alpha)
    T_L_P_matrix = read_transform_file(T_L_P) if T_L_P else None
    res = calibrate_mocap(
        log, params, image_topic=image_topic, camera_body=camera_body, landmark_markers=markers, landmark_body=landmark_body,
        depth_topic=depth_topic, pattern=spec, T_L_P=T_L_P_matrix, show_progress=not quiet,
    )
    d = res.to_dict()
    est = res.batch.estimate
    rows = [
        [name, float(est.T[i, 3]) * 1e3, float(est.translation_std_m[i]) * 1e3] for i, name in enumerate(("x", "y", "z"))
    ]
    click.echo(render_table(["T_M_C translation", "value [mm]", "std [mm]"], rows, title=f"{log}: camera in marker frame (batch, robust mean on SE(3))"))
    q = d["T_M_C"]["quaternion_wxyz"]
    click.echo(render_table(["quaternion w", "x", "y", "z", "rot std x [deg]", "y", "z"],
                            [[*map(float, q), *map(float, est.rotation_std_deg)]]))
    rp = d["reprojection_px"]
    on_dt = float(((res.online.T[-1][:3, 3] - est.T[:3, 3]) ** 2).sum() ** 0.5)
    summary = [[res.frames_used, res.frames_total, res.rejected["no_pattern"], res.rejected["blur"], res.rejected["reprojection"],
                res.rejected["no_mocap"], rp["median"], rp["max"], on_dt * 1e3]]
    click.echo(render_table(["frames used", "total", "no pattern", "blur", "reproj", "no mocap", "reproj median [px]", "max [px]",
                             "online-batch [mm]"], summary))
    if res.floor is not None:
        f = res.floor
        click.echo(render_table(["floor check", "RMS before [m]", "RMS after [m]", "points", "frames"],
                                [["z = 0", f.rms_before_m, f.rms_after_m, f.n_points, f.n_frames]]))
    echo_warnings(res.warnings)
    if json_path:
        write_document(json_path, d)
    if yaml_path:
        write_calibration_yaml(yaml_path, res)
    if out_dir:
        from mavtool.calib.mocap_plots import plot_calibration

        for p in plot_calibration(res, out_dir):
            click.echo(f"plot: {p}", err=True)
