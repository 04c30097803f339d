"""Embedded footprint of the exported controllers: the float32 C library cross-compiled for a
Cortex-M7 (``arm-none-eabi-gcc -mcpu=cortex-m7 -mfpu=fpv5-sp-d16 -mfloat-abi=hard -mthumb -O2``),
its ``.text``/``.data``/``.bss`` sizes (``arm-none-eabi-size``) and its undefined symbols
(``arm-none-eabi-nm -u``): no allocator may appear. Also the host step time of the same library
(double and float32) measured inside it, through the software-in-the-loop shim.

The cross compiler is Debian's ``gcc-arm-none-eabi``; this suite installs it when it can (root
and a package mirror) and otherwise reports that it could not.
"""

from __future__ import annotations

import shutil
import subprocess
import tempfile
from pathlib import Path

from workbench.export.sil import export_controller, software_in_the_loop
from workbench.study.loader import validate_study_dict

_FLAGS = ["-mcpu=cortex-m7", "-mfpu=fpv5-sp-d16", "-mfloat-abi=hard", "-mthumb", "-O2",
          "-Wall", "-Wextra", "-Werror", "-std=c99", "-ffunction-sections", "-fdata-sections"]
_ALLOCATORS = ("malloc", "calloc", "realloc", "free", "_sbrk", "_malloc_r", "_free_r")


def _studies() -> dict[str, dict]:
    scenarios = [{"kind": "initial_tilt", "pitch_deg": 3, "duration_s": 2},
                 {"kind": "push", "duration_s": 3}]
    return {
        "planar": {"name": "bench_export_planar", "scenarios": scenarios,
                   "controllers": {"lqr": {"kind": "lqr", "integral": True}}},
        "spatial": {"name": "bench_export_spatial", "model": {"kind": "spatial"},
                    "scenarios": scenarios, "controllers": {"lqr": {"kind": "lqr", "integral": True}}},
    }


def _install_cross_compiler() -> bool:
    if shutil.which("arm-none-eabi-gcc"):
        return True
    if shutil.which("apt-get") is None:
        return False
    for command in (["apt-get", "update", "-qq"],
                    ["apt-get", "install", "-y", "-qq", "--no-install-recommends",
                     "gcc-arm-none-eabi", "libnewlib-arm-none-eabi"]):
        if subprocess.run(command, capture_output=True).returncode != 0:
            return False
    return shutil.which("arm-none-eabi-gcc") is not None


def _cross_sizes(folder: Path) -> dict:
    obj = folder / "controller_m7.o"
    subprocess.run(["arm-none-eabi-gcc", *_FLAGS, "-c", str(folder / "controller.c"), "-o",
                    str(obj)], check=True, capture_output=True)
    text = subprocess.run(["arm-none-eabi-size", str(obj)], check=True, capture_output=True,
                          text=True).stdout.splitlines()[1].split()
    undefined = subprocess.run(["arm-none-eabi-nm", "-u", str(obj)], check=True,
                               capture_output=True, text=True).stdout.split()
    return {"text_bytes": int(text[0]), "data_bytes": int(text[1]), "bss_bytes": int(text[2]),
            "undefined_symbols": sorted(s for s in undefined if s != "U"),
            "calls_an_allocator": any(a in undefined for a in _ALLOCATORS)}


_FLAGS_DOUBLE = ["-mcpu=cortex-m7", "-mfpu=fpv5-d16", "-mfloat-abi=hard", "-mthumb", "-O2",
                 "-Wall", "-Wextra", "-Werror", "-std=c99", "-ffunction-sections", "-fdata-sections"]


def _cross_sizes_nmpc(folder: Path, precision: str = "double") -> dict:
    """The NMPC library (controller, generated RTI, DAQP) for a Cortex-M7: in double with a
    double-precision FPU, in float32 with a single-precision one. Summed section sizes, where an
    allocator is referenced, and (float32) where double arithmetic is left (soft-float calls
    ``__aeabi_d*`` on that FPU)."""
    totals = {"text_bytes": 0, "data_bytes": 0, "bss_bytes": 0}
    allocating, soft_double = [], []
    flags = (_FLAGS_DOUBLE if precision == "double"
             else [*_FLAGS, "-DDAQP_SINGLE_PRECISION"])
    sources = [folder / "controller.c", folder / "rti_core.c", folder / "rti_generated.c",
               *sorted((folder / "daqp" / "src").glob("*.c"))]
    for source in sources:
        obj = source.with_suffix(".m7.o")
        # As the exported Makefile: DAQP's sources without their one upstream unused parameter.
        quiet = ["-Wno-unused-parameter"] if source.parent.name == "src" else []
        subprocess.run(["arm-none-eabi-gcc", *flags, *quiet, "-I", str(folder),
                        "-I", str(folder / "daqp" / "include"),
                        "-c", str(source), "-o", str(obj)], check=True, capture_output=True)
        text = subprocess.run(["arm-none-eabi-size", str(obj)], check=True, capture_output=True,
                              text=True).stdout.splitlines()[1].split()
        for key, value in zip(totals, text[:3]):
            totals[key] += int(value)
        undefined = subprocess.run(["arm-none-eabi-nm", "-u", str(obj)], check=True,
                                   capture_output=True, text=True).stdout.split()
        if any(a in undefined for a in _ALLOCATORS):
            allocating.append(source.name)
        if any(name.startswith("__aeabi_d") or name.startswith("__aeabi_f2d") for name in undefined):
            soft_double.append(source.name)
    return {**totals, "allocating_files": allocating, "soft_double_files": soft_double}


def _nmpc(tmp: str, cross: bool) -> dict:
    """The planar NMPC (N = 50) exported in double and float32: host step time inside the
    library, the deviation from the Python controller, and the footprints."""
    study = {"name": "bench_export_nmpc", "model": {"kind": "planar", "torque_limit_Nm": 30},
             "controllers": {"mpc": {"kind": "nmpc", "integral": True, "horizon_s": 1.0,
                                     "dt_s": 0.02}},
             "scenarios": [{"kind": "initial_tilt", "pitch_deg": 10, "duration_s": 3}]}
    config = validate_study_dict(study)
    out = {}
    for precision, tag in (("double", ""), ("float32", "_float32")):
        folder = Path(tmp) / f"nmpc_{precision}"
        export_controller(config, "mpc", folder, precision=precision)
        report = software_in_the_loop(config, "mpc", folder)
        key = f"nmpc_planar_N50{tag}"
        out.update({f"{key}_step_median_us": report.step_time_median_us,
                    f"{key}_step_max_us": report.step_time_max_us,
                    f"{key}_max_torque_difference_Nm": report.max_torque_difference_Nm,
                    f"{key}_fallback_steps": report.fallback_steps})
        if cross:
            size = _cross_sizes_nmpc(folder, precision)
            out.update({f"{key}_m7_{k}": v for k, v in size.items() if not k.endswith("_files")})
            # DAQP allocates its workspace in bb_init (setup_daqp); bb_step does not (a test
            # counts allocator calls around it at run time).
            out[f"{key}_m7_allocator_referenced_in"] = " ".join(size["allocating_files"]) or "none"
            if precision == "float32":
                out[f"{key}_m7_soft_double_in"] = " ".join(size["soft_double_files"]) or "none"
    return out


def run() -> dict:
    """Sizes on a Cortex-M7 and host step times of the exported LQR and NMPC libraries."""
    cross = _install_cross_compiler()
    results, sizes, steps = {}, {}, {}
    with tempfile.TemporaryDirectory() as tmp:
        for which, study in _studies().items():
            config = validate_study_dict(study)
            times = {}
            for precision in ("double", "float32"):
                folder = Path(tmp) / f"{which}_{precision}"
                export_controller(config, "lqr", folder, precision=precision)
                report = software_in_the_loop(config, "lqr", folder)
                times[precision] = report
                if precision == "float32" and cross:
                    sizes[which] = _cross_sizes(folder)
            base = times["double"].step_time_median_us
            for precision, report in times.items():
                results[f"{which}_{precision}_host_step"] = {
                    "median_ms": report.step_time_median_us * 1e-3,
                    "min_ms": report.step_time_median_us * 1e-3,
                    "max_ms": report.step_time_max_us * 1e-3, "repeats": 1,
                    "ratio_to_baseline": report.step_time_median_us / base,
                    "max_torque_difference_Nm": report.max_torque_difference_Nm}
                steps[f"{which}_{precision}_step_median_us"] = report.step_time_median_us
                steps[f"{which}_{precision}_step_max_us"] = report.step_time_max_us
                steps[f"{which}_{precision}_max_torque_difference_Nm"] = \
                    report.max_torque_difference_Nm
        nmpc = _nmpc(tmp, cross)
    out = {
        "benchmark": "exported_controllers",
        "baseline": "the same library in double precision (host step, measured inside it)",
        "description": "exported LQR laws (integral action): host step time (median, max), "
                       "and the float32 library cross-compiled for a Cortex-M7; the exported "
                       "planar NMPC (RTI, N = 50, double and float32): host step time, the "
                       "float32 deviation and both footprints",
        "results": results,
        "cross_compiler": "arm-none-eabi-gcc " + " ".join(_FLAGS) if cross else "not available",
    }
    out.update(steps)
    out.update(nmpc)
    for which, size in sizes.items():
        out[f"{which}_m7_text_bytes"] = size["text_bytes"]
        out[f"{which}_m7_data_bytes"] = size["data_bytes"]
        out[f"{which}_m7_bss_bytes"] = size["bss_bytes"]
        out[f"{which}_m7_calls_an_allocator"] = int(size["calls_an_allocator"])
        out[f"{which}_m7_undefined_symbols"] = " ".join(size["undefined_symbols"]) or "none"
    return out
