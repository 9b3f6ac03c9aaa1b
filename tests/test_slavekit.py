"""CoreSlave's fmi2GetReal / fmi2SetReal through its table of lists against pythonfmu's own loop over
getters and setters, on the five slave classes themselves (the FMUs' bit-for-bit state replay is in
test_fmu_import.py)."""

import importlib

import pytest
from pythonfmu import Fmi2Slave, Real

from cosim.runtime.build import SLAVES

CLASSES = []
for _model, _file in SLAVES.items():
    _module = importlib.import_module("fmus." + _file[:-3].replace("/", "."))
    CLASSES.append(getattr(_module, _model))


def _slave(cls):
    slave = cls(instance_name="one", resources=None)
    slave.setup_experiment(0.0)
    slave.enter_initialization_mode()
    return slave


def _refs(slave, causality=None, kind=Real):
    return [v.value_reference for v in slave.vars.values() if isinstance(v, kind)
            and (causality is None or v.causality.name == causality)]


def _raises(call):
    try:
        call()
    except Exception as exc:              # the type and message are what is compared
        return type(exc), str(exc)
    return None


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.__name__)
def test_get_and_set_real_give_what_pythonfmus_loop_gives(cls):
    slave = _slave(cls)
    reals = _refs(slave)
    assert slave.get_real(reals) == Fmi2Slave.get_real(slave, reals)
    # every settable Real (inputs, parameters, their elements) set through the table, read back
    # through pythonfmu's getters, in a shuffled order and with ints among the values
    settable = [v.value_reference for v in slave.vars.values()
                if isinstance(v, Real) and v.setter is not None]
    order = settable[::-1]
    values = [float(i % 7) + 0.25 if i % 3 else i for i in range(len(order))]
    slave.set_real(order, values)
    assert Fmi2Slave.get_real(slave, order) == [float(v) for v in values]
    assert all(type(v) is float for v in slave.get_real(reals))
    assert all(type(v) is float for values in slave.inputs.values() for v in values)
    # the outputs are the lists the core publishes into, read through the table (a new instance:
    # the arbitrary values above are no valid parameters, e.g. an albedo of 3.25)
    slave = _slave(cls)
    if not isinstance(slave.params.get("albedo_model"), str):
        return
    slave.params["albedo_model"] = "constant"
    slave.exit_initialization_mode()
    outputs = _refs(slave, "output")
    before = {name: values for name, values in slave.outputs.items()}
    slave.do_step(0.0, 1.0)
    assert all(slave.outputs[name] is before[name] for name in before)
    assert slave.get_real(outputs) == Fmi2Slave.get_real(slave, outputs)


@pytest.mark.parametrize("cls", CLASSES, ids=lambda c: c.__name__)
def test_wrong_types_and_references_fail_as_in_pythonfmu(cls):
    slave = _slave(cls)
    reals = _refs(slave)
    inputs = _refs(slave, "input") or [v.value_reference for v in slave.vars.values()
                                       if isinstance(v, Real) and v.setter is not None]
    others = [v.value_reference for v in slave.vars.values() if not isinstance(v, Real)]
    outputs = _refs(slave, "output")
    unknown = max(slave.vars) + 10
    cases = [("get", reals[:2] + others[:1]), ("get", [unknown]), ("get", reals[:1] + [unknown]),
             ("set", (inputs[:1], ["abc"])), ("set", (inputs[:2], [1.0, None])),
             ("set", (inputs[:1] + others[:1], [1.0, 2.0])), ("set", ([unknown], [1.0])),
             ("set", (outputs[:1], [1.0])), ("set", (inputs[:2] + [unknown], [1.0]))]
    for what, args in cases:
        ours = _raises(lambda: slave.get_real(args) if what == "get" else slave.set_real(*args))
        theirs = _raises(lambda: Fmi2Slave.get_real(slave, args) if what == "get"
                         else Fmi2Slave.set_real(slave, *args))
        assert ours == theirs, (what, args, ours, theirs)
    assert _raises(lambda: slave.get_real(others[:1] or [unknown])) is not None


def test_publish_fills_the_lists_in_place_and_refuses_a_wrong_length():
    slave = _slave(CLASSES[2])           # CssAlbedo
    held = slave.outputs["sHat_B"]
    slave.publish({"sHat_B": [1.0, 0.0, 0.0], "not_an_output": [3.0]})
    assert slave.outputs["sHat_B"] is held and held == [1.0, 0.0, 0.0]
    with pytest.raises(ValueError, match="gave 2 values for sHat_B, which has 3"):
        slave.publish({"sHat_B": [1.0, 0.0]})
    assert held == [1.0, 0.0, 0.0]
