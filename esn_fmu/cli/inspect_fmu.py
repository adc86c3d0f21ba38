"""``esn-fmu inspect``: an FMU's interfaces and variables (an SSP system's connectors, components
and connections), and the limits and scaling a run would use."""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path
from typing import Any

from ..config import ControllerConfig, FmuPlantConfig, RunConfig
from ..errors import FmuConfigError
from ..fmu import describe_fmu
from ..fmu.ssp import describe_ssp, is_ssp
from ..plants import open_plant
from ..references import reference_region
from ..runner import declaration_problems
from .flags import add_reference_arguments, config_arguments, default_of
from .options import reference_from_args, variable_names
from .output import EXIT_OK, say


def add_parser(sub: Any) -> None:
    """Add the command to the ``esn-fmu`` parser's subcommands."""
    p_inspect = sub.add_parser(
        "inspect",
        help="list an FMU's interfaces, inputs, outputs and parameters",
        description="Show an FMU's FMI version, interfaces and variables (causality, "
        "variability, type, start value, unit, min, max, nominal), and the actuator limits "
        "and scaling a run would use.",
    )
    p_inspect.add_argument("fmu", type=Path, help="the .fmu file")
    config_arguments(
        p_inspect.add_argument_group(
            "what a run would use (as for run; --scaling identify runs its excitation)"
        ),
        "fmu.inputs",
        "fmu.outputs",
        "fmu.scaling",
        "fmu.input_min",
        "fmu.input_max",
        "fmu.step_size",
    )
    add_reference_arguments(
        p_inspect.add_argument_group("the run's reference (what --scaling visited scales by)")
    )
    p_inspect.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    say(describe_ssp(args.fmu) if is_ssp(args.fmu) else describe_fmu(args.fmu))
    inputs = variable_names(args.input or list(default_of("fmu.inputs")))
    outputs = variable_names(args.output or list(default_of("fmu.outputs")))
    reference = reference_from_args(args, None, outputs)
    run_config = RunConfig(
        steps=RunConfig().steps if args.steps is None else args.steps,
        **({} if reference is None else {"reference": reference}),
    )
    try:
        config = FmuPlantConfig(
            path=args.fmu,
            inputs=inputs,
            outputs=outputs,
            scaling=args.scaling or default_of("fmu.scaling"),
            input_min=args.input_min,
            input_max=args.input_max,
            step_size=args.step_size,
        )
        plant = open_plant(config, region=reference_region(run_config))
    except FmuConfigError as exc:
        flags = " ".join([f"--input {n}" for n in inputs] + [f"--output {n}" for n in outputs])
        say(f"  a run with {flags} cannot start: {exc}")
        return EXIT_OK
    try:
        say("\n".join(plant.resolution.summary(ControllerConfig().noise_std)))
        run_config = replace(run_config, plant=plant.config)
        for problem in declaration_problems(run_config, plant):
            say(f"  warning: {problem}")
    finally:
        plant.close()
    return EXIT_OK
