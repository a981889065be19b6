"""The contour-net command as a user runs it: a real subprocess, JSON on the last line."""
import json
import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def run_cli(*args, check=True):
    proc = subprocess.run([sys.executable, '-m', 'contour_net', *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=600)
    if check:
        assert proc.returncode == 0, proc.stderr
    return proc


def last_json(proc):
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_trace_star_json_meets_the_issue_figures(tmp_path):
    png = tmp_path / 'star.png'
    summary = last_json(run_cli('trace', '--dims', '2', '--shape', 'star', '--json', '--png', str(png)))
    assert summary['contacts'] >= 35
    assert summary['phase_forwards'] == summary['contacts']
    assert summary['perimeter_coverage'] >= 0.95
    for key in ('sim_time_s', 'wall_s'):
        assert summary[key] > 0
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def test_trace_with_normal_phase_traces_the_same_scene_another_way():
    plain = last_json(run_cli('trace', '--shape', 'square', '--seed', '3', '--steps', '2000', '--json'))
    normal = last_json(run_cli('trace', '--shape', 'square', '--seed', '3', '--steps', '2000',
                               '--normal-phase', '--json'))
    assert normal['normal_phase'] and not plain['normal_phase']
    assert (normal['scale'], normal['rotation_deg']) == (plain['scale'], plain['rotation_deg'])    # one scene
    assert (normal['contacts'], normal['perimeter_coverage']) != (plain['contacts'], plain['perimeter_coverage'])
    for run in (plain, normal):
        assert run['contacts'] > 10 and run['contacts'] == run['phase_forwards'] and run['perimeter_coverage'] > 0.8


def test_recover_finds_a_star_the_papers_controller_loses_for_good():
    # seed 71: after 4 contacts the probe slips off a tip and circles free for the rest of the run
    lost = last_json(run_cli('trace', '--seed', '71', '--json'))
    found = last_json(run_cli('trace', '--seed', '71', '--recover', '--json'))
    assert (lost['scale'], lost['rotation_deg']) == (found['scale'], found['rotation_deg'])    # one scene
    assert lost['contacts'] < 10 and lost['perimeter_coverage'] < 0.5 and lost['recovery_forwards'] == 0
    assert found['search_recovery'] and found['recovery_forwards'] >= 1 and found['stride_forwards'] >= 30
    assert found['contacts'] >= 35 and found['perimeter_coverage'] >= 0.95


def test_robustness_small_sweep_json(tmp_path):
    png = tmp_path / 'fig3b.png'
    result = last_json(run_cli('robustness', '--trials', '4', '--levels', '0.5,1', '--budget', '20000',
                               '--no-progress', '--json', '--png', str(png)))
    assert result['levels'] == [0.5, 1.0]
    assert result['success_rate'][0] == 1.0      # a near-flat surface is always scanned
    assert len(result['success_rate']) == 2
    assert png.is_file()
    assert not result['search_recovery']


def test_robustness_recover_runs_the_sweep_with_search_recovery():
    result = last_json(run_cli('robustness', '--trials', '4', '--levels', '0.5', '--budget', '20000',
                               '--recover', '--no-progress', '--json'))
    assert result['search_recovery'] and result['success_rate'] == [1.0]


def test_evaluate_recovery_quick_tables_both_behaviours_on_the_same_starts(tmp_path):
    result = last_json(run_cli('evaluate', '--experiment', 'recovery', '--quick', '--no-progress', '--json',
                               '--out-dir', str(tmp_path)))
    off, on = result['planar_star']['off'], result['planar_star']['on']
    assert off['reached_35'] < 1.0 <= on['reached_35']        # 40 seeds: some stars are lost without it
    assert set(result['antenna']['on']) == {'torus', 'octahedron', 'soccer_ball', 'cube', 'tetrahedron'}
    assert all(r['reached_35'] == 1.0 for r in result['antenna']['on'].values())
    assert (tmp_path / 'beyond_recovery.png').read_bytes()[:4] == b'\x89PNG'
    # The same experiment from Python, no command line: the same JSON but for the figure's path.
    from contour_net.experiments.parallel import compute_on
    from contour_net.experiments.registry import run_experiment
    with compute_on(workers=2):
        from_python = run_experiment('recovery', out_dir=str(tmp_path / 'python'), quick=True, progress=False).result
    assert from_python.pop('png') == str(tmp_path / 'python' / 'beyond_recovery.png')
    result.pop('png')
    assert json.loads(json.dumps(from_python, sort_keys=True)) == result


@pytest.mark.parametrize('verb', ['trace', 'robustness', 'dataset', 'train', 'score', 'evaluate', 'demo', 'up', 'bag'])
def test_every_verb_has_help(verb):
    proc = run_cli(verb, '--help')
    assert 'usage: contour-net ' + verb in proc.stdout


def test_a_bad_params_file_is_refused_naming_file_and_parameter(tmp_path):
    bad = tmp_path / 'bad.yaml'
    good = open(os.path.join(ROOT, 'config', 'contour_net_2d.yaml')).read()
    bad.write_text(good.replace('gamma: 4.0', 'gamma: -4.0'))
    proc = run_cli('trace', '--params-file', str(bad), check=False)
    assert proc.returncode == 2
    assert str(bad) in proc.stderr and 'gamma' in proc.stderr and '> 0' in proc.stderr


def test_bad_levels_are_refused_with_a_reason():
    proc = run_cli('robustness', '--levels', '1:0:0.5', check=False)
    assert proc.returncode == 2 and '--levels' in proc.stderr


@pytest.mark.parametrize('shape', ['torus', 'octahedron', 'soccer_ball', 'cube', 'tetrahedron'])
def test_trace_3d_json_gives_35_contacts(shape, tmp_path):
    png = tmp_path / f'{shape}.png'
    summary = last_json(run_cli('trace', '--dims', '3', '--shape', shape, '--json', '--png', str(png)))
    assert summary['contacts'] >= 35
    assert summary['phase_forwards'] == summary['contacts']
    d = summary['contact_distance']
    assert 14.0 < d['min'] <= d['mean'] <= d['max'] < 38.0     # objects lie 14.75-36.5 units out
    assert png.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def test_trace_3d_refuses_a_2d_shape():
    proc = run_cli('trace', '--dims', '3', '--shape', 'star', check=False)
    assert proc.returncode == 2 and 'soccer_ball' in proc.stderr


def test_dataset_train_and_score_a_model_on_unseen_data(tmp_path):
    train, test, model = tmp_path / 'train.npz', tmp_path / 'test.npz', tmp_path / 'model.npz'
    made = last_json(run_cli('dataset', '--dims', '3', '--per-shape', '10', '--seed', '1', '-o', str(train),
                             '--no-progress', '--json'))
    assert made['samples'] == 30 and made['full_scans'] == 1.0
    run_cli('dataset', '--dims', '3', '--per-shape', '10', '--seed', '2', '-o', str(test), '--no-progress')
    trained = last_json(run_cli('train', '--data', str(train), '-o', str(model), '--hidden', '50',
                                '--features', 'invariant', '--json'))
    assert trained['train_accuracy'] > 0.9
    scored = last_json(run_cli('score', '--model', str(model), '--data', str(test), '--json'))
    assert scored['n'] == 30 and sum(map(sum, scored['confusion'])) == 30
    assert scored['class_names'] == ['soccer_ball', 'cube', 'tetrahedron']
    assert scored['accuracy'] > 0.6


def test_a_corrupt_model_file_is_refused_by_name(tmp_path):
    bad = tmp_path / 'broken.npz'
    bad.write_bytes(b'PK\x03\x04 not really a zip')
    data = tmp_path / 'd.npz'
    run_cli('dataset', '--dims', '3', '--per-shape', '2', '-o', str(data), '--no-progress')
    proc = run_cli('score', '--model', str(bad), '--data', str(data), check=False)
    assert proc.returncode == 2 and 'broken.npz' in proc.stderr


def test_the_shipped_default_model_recognises_unseen_scans(tmp_path):
    data = tmp_path / 'unseen.npz'
    run_cli('dataset', '--dims', '3', '--per-shape', '15', '--seed', '4242', '-o', str(data), '--no-progress')
    scored = last_json(run_cli('score', '--model', 'default', '--data', str(data), '--json'))
    assert scored['n'] == 45
    assert scored['accuracy'] >= 0.9          # 98.7 % on 300 unseen scans (docs/REPRODUCTION.md)


def test_evaluate_contacts_quick_shows_accuracy_growing_with_contacts_and_calibration_helping(tmp_path):
    result = last_json(run_cli('evaluate', '--experiment', 'contacts', '--quick', '--no-progress', '--json',
                               '--out-dir', str(tmp_path)))
    assert result['contacts'] == [5, 10, 15, 20, 25, 30, 35] and len(result['accuracy']) == 7
    assert result['accuracy'][0] < result['accuracy'][-1] and result['accuracy'][-1] >= 0.95
    assert result['accuracy'][1] > result['accuracy_full_scan_model'][1]       # trained on partial scans too
    assert result['ece_after'] < result['ece_before']
    at_099 = next(p for p in result['early'] if p['threshold'] == 0.99)
    assert at_099['accuracy'] >= 0.95 and at_099['mean_contacts'] <= 20
    assert (tmp_path / 'beyond_contacts.png').read_bytes()[:4] == b'\x89PNG'


def test_evaluate_unknown_quick_separates_objects_the_model_never_saw(tmp_path):
    result = last_json(run_cli('evaluate', '--experiment', 'unknown', '--quick', '--no-progress', '--json',
                               '--out-dir', str(tmp_path)))
    assert result['unknown'] == ['torus', 'octahedron'] and result['known_scans'] == 300
    assert result['auroc'] >= 0.95 > result['auroc_top_probability']
    assert result['known_accuracy'] >= 0.95 and result['unknown_rejected'] > 0.3
    assert (tmp_path / 'beyond_unknown.png').read_bytes()[:4] == b'\x89PNG'


def test_evaluate_learn_quick_teaches_the_shipped_model_a_torus_keeping_the_old_objects(tmp_path):
    result = last_json(run_cli('evaluate', '--experiment', 'learn', '--quick', '--no-progress', '--json',
                               '--out-dir', str(tmp_path)))
    assert result['shots'] == [1, 3, 10, 30] and result['new_object'] == 'torus'
    at_10 = result['shots'].index(10)
    assert result['new_accuracy'][at_10] >= 0.85 > result['new_accuracy_network'][at_10]   # 94.0 / 49.3 % full
    assert min(result['old_accuracy']) >= 0.95                                             # 98.7 % full
    assert (tmp_path / 'beyond_learn.png').read_bytes()[:4] == b'\x89PNG'


def test_evaluate_cluster_quick_finds_the_objects_once_clusters_are_named(tmp_path):
    result = last_json(run_cli('evaluate', '--experiment', 'cluster', '--quick', '--no-progress', '--json',
                               '--out-dir', str(tmp_path)))
    rows = {(r['objects'], r['method'], r['clusters']): r for r in result['rows']}
    assert set(result['objects']['5']) == {'soccer_ball', 'cube', 'tetrahedron', 'torus', 'octahedron'}
    assert rows[3, 'kmeans', 30]['ari_named'] >= 0.9 and rows[5, 'kmeans', 50]['ari_named'] >= 0.8
    assert rows[3, 'kmeans', 3]['ari_clusters'] < 0.8          # as many clusters as objects do not find them
    assert (tmp_path / 'beyond_cluster.png').read_bytes()[:4] == b'\x89PNG'


def test_train_novelty_without_held_out_scans_is_refused(tmp_path):
    proc = run_cli('train', '--data', 'nowhere.npz', '--novelty', '-o', str(tmp_path / 'm.npz'), check=False)
    assert proc.returncode == 2 and 'give --calibrate' in proc.stderr and not (tmp_path / 'm.npz').exists()


def test_dataset_refuses_shapes_its_world_does_not_have(tmp_path):
    proc = run_cli('dataset', '--dims', '3', '--per-shape', '1', '--shapes', 'torus,star', '-o', str(tmp_path / 'd.npz'),
                   check=False)
    assert proc.returncode == 2 and 'torus, octahedron, soccer_ball' in proc.stderr and not (tmp_path / 'd.npz').exists()


def test_trace_pair_reports_each_antennas_contacts_and_the_crossings(tmp_path):
    proc = run_cli('trace', '--dims', '3', '--pair', '--shape', 'cube', '--seed', '4', '--steps', '1500', '--json',
                   '--png', str(tmp_path / 'pair.png'))
    assert proc.returncode == 0, proc.stderr
    summary = last_json(proc)
    assert summary['antennas'] == ['left', 'right'] and len(summary['contacts']) == 2
    assert summary['contacts'] == summary['phase_forwards'] and min(summary['contacts']) >= 1 and sum(summary['contacts']) > 15
    assert summary['coordination'] == 'attention_beside' and summary['crossings'] == 0
    assert summary['min_clearance'] >= 1.0
    assert (tmp_path / 'pair.png').read_bytes()[:4] == b'\x89PNG'
    assert summary['shafts'] == 'pass_through' and summary['partner_contacts'] == 0
    # on a real head's world independent antennae meet: stopped, never crossing; each CPG tells the
    # meeting from the object (both feel each), so its forwards are its object contacts only
    real = last_json(run_cli('trace', '--dims', '3', '--pair', '--shape', 'cube', '--seed', '4', '--steps', '1500',
                             '--coordination', 'independent', '--shafts', 'obstacles', '--json'))
    assert real['crossings'] == 0 and real['partner_contacts'] > 0 and real['min_clearance'] >= 1.0
    assert real['phase_forwards'] == real['contacts'] and min(real['partner_touches']) >= real['partner_contacts']
    refused = run_cli('trace', '--dims', '2', '--pair', check=False)
    assert refused.returncode == 2 and 'give --dims 3' in refused.stderr
