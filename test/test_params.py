"""Params files: the ROS form, safe YAML, and refusals that name the file and the problem."""
import pytest

from contour_net.model.params import CONTOUR_NET_PARAMS, ContourNetParams, ParamsFileError, config_dir, read_params_file

FULL = (config_dir() / 'contour_net_2d.yaml').read_text()


def test_config_files_are_node_shell_files_with_every_parameter():
    for dims in (2, 3):
        nodes = read_params_file(config_dir() / f'contour_net_{dims}d.yaml')
        assert set(nodes['cpg_node']) == {spec.name for spec in CONTOUR_NET_PARAMS}


def test_a_file_missing_a_parameter_is_refused(tmp_path):
    path = tmp_path / 'p.yaml'
    path.write_text('cpg_node:\n  ros__parameters:\n    gamma: 4.0\n')
    with pytest.raises(ParamsFileError, match='missing parameter.*mu_searching'):
        ContourNetParams.from_file(path)


@pytest.mark.parametrize('text,needle', [
    (FULL.replace('gamma', 'gama'), 'unknown parameter(s) gama'),
    (FULL.replace('dt: 0.02', 'dt: .nan'), "'dt'"),
    (FULL.replace('normal_phase: false', 'normal_phase: 3'), 'normal_phase'),
    ('cpg_node:\n  params:\n    dt: 0.02\n', 'ros__parameters'),
    ('cpg_node: [1, 2\n', 'not valid YAML'),
    ('other_node:\n  ros__parameters: {}\n', "no section for node 'cpg_node'"),
    ('!!python/object/apply:os.system ["true"]\n', 'not valid YAML'),
])
def test_bad_files_are_refused_with_the_file_named(tmp_path, text, needle):
    path = tmp_path / 'p.yaml'
    path.write_text(text)
    with pytest.raises(ParamsFileError) as info:
        ContourNetParams.from_file(path)
    assert str(path) in str(info.value)
    assert needle in str(info.value)


def test_missing_file_names_the_file(tmp_path):
    with pytest.raises(ParamsFileError, match='nope.yaml'):
        ContourNetParams.from_file(tmp_path / 'nope.yaml')
