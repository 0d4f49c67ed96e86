"""The CLI's interrupt survives being rebuilt from its arguments (SimPy) and being pickled (workers).

``lpvgen cosim`` interrupted by SIGINT/SIGTERM printed "internal error: ValueError: 'SIGINT' is not a
valid Signals": SimPy re-raises a failed process's exception as ``type(e)(*e.args)``.
"""

import pickle
import signal

import pytest
import simpy

from lpvgen.runtime.interrupts import Interrupted


@pytest.mark.parametrize("signum, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_an_interrupt_rebuilt_from_its_args_or_pickled_keeps_its_signal(signum, code):
    original = Interrupted(signum)
    for copy in (type(original)(*original.args), pickle.loads(pickle.dumps(original))):
        assert isinstance(copy, Interrupted) and copy.signum == signum and copy.exit_code == code


def test_an_interrupt_inside_a_simpy_process_reaches_the_caller_as_itself():
    env = simpy.Environment()

    def process():
        yield env.timeout(1.0)
        raise Interrupted(signal.SIGINT)

    env.process(process())
    with pytest.raises(Interrupted) as caught:
        env.run()
    assert caught.value.exit_code == 130 and str(caught.value) == "SIGINT"
