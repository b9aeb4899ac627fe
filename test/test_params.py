"""Parameter schema and presets: one source, refusals that name value and range."""

from btsmc_ros.core import params
from btsmc_ros.core.params import load_preset, ParameterError, read_params_file, SPECS
import pytest


def test_recommended_sets_every_parameter_and_paper_overrides_only_numbers():
    rec = read_params_file(params.preset_path('recommended'))
    missing = [n for n, s in SPECS.items() if s.default is None and n not in rec]
    assert missing == []
    paper = load_preset('paper')
    assert paper['observer.L'] == [3.0, 3.0, 3.0]
    assert paper['observer.k1'] == 0.75
    assert paper['gain.adaptation_rate'] == 1000.0 and paper['gain.K_a0'] == 10.0
    assert paper['gain.F'] == 0.05 and paper['gain.eps'] == 0.05
    assert load_preset('recommended')['observer.k1'] == 1.0


@pytest.mark.parametrize('name, value, fragment', [
    ('observer.k1', 1.5, 'observer.k1=1.5: out of range [0.0, 1.0]'),
    ('gain.eps', 0.0, 'gain.eps=0.0: out of range'),
    ('observer.L', [1.0, 2.0], 'needs 3 values'),
    ('switching.mode', 'tanh', "one of ('implicit', 'sign', 'sat')"),
    ('sim.rate', float('nan'), 'sim.rate=nan: out of range'),
    ('gain.K_a0', 'ten', 'must be float'),
    ('sim.seed', 1.5, 'must be int'),
])
def test_invalid_values_are_refused_with_name_and_range(name, value, fragment):
    with pytest.raises(ParameterError, match=None) as info:
        params.validate(name, value)
    assert fragment in str(info.value)


def test_overrides_validated_and_unknown_names_refused(tmp_path):
    with pytest.raises(ParameterError, match='gain.F'):
        load_preset('recommended', {'gain.F': -1.0})
    bad = tmp_path / 'typo.yaml'
    bad.write_text('/**:\n  ros__parameters:\n    gain:\n      epsilon: 0.1\n')
    with pytest.raises(ParameterError, match="unknown parameter 'gain.epsilon'"):
        load_preset(str(bad))


def test_node_section_overrides_wildcard(tmp_path):
    f = tmp_path / 'p.yaml'
    f.write_text('/**:\n  ros__parameters:\n    gain:\n      F: 0.1\n'
                 'controller:\n  ros__parameters:\n    gain:\n      F: 0.2\n')
    assert read_params_file(f)['gain.F'] == 0.1
    assert read_params_file(f, 'controller')['gain.F'] == 0.2


def test_default_topic_lists_come_from_the_topic_table():
    """What is recorded and shown by default are topics of the package's contract."""
    from btsmc_ros import topics
    p = load_preset('recommended')
    assert p['bag.topics'] == list(topics.RECORDED)
    assert p['viewer.topics'] == list(topics.VIEWED)
    for name in topics.RECORDED + topics.VIEWED:
        assert topics.type_of(name) is not None, name
