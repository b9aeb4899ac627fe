"""btsmc-bench: a small selection end to end, table and JSON schema."""

import json

from btsmc_ros import bench
import pytest


def test_plan_covers_sensible_combinations_only():
    runs = bench.plan(bench.CONTROLLERS, bench.OBSERVERS, bench.PRESETS, bench.SWITCHING,
                      bench.RATES)
    names = [r['name'] for r in runs]
    # barrier 3 observers x 2 presets x 3 switchings x 3 rates, ASMC the proposed observer
    # only, Kanayama one per rate; the smooth-theta_d preset: sgn, 3 gain laws x 5 rates.
    assert len(names) == len(set(names)) == 54 + 18 + 3 + 15
    assert 'kanayama/proposed/recommended/-/100Hz' in names
    assert 'fixed_gain/proposed/paper_smooth/sign/2000Hz' in names
    assert not any(n.startswith('asmc/tlo') for n in names)
    assert not any('500Hz' in n or 'fixed_gain' in n for n in names if 'smooth' not in n)


def test_bench_writes_table_and_json(tmp_path, capsys):
    out = tmp_path / 'b.json'
    rc = bench.main(['--controllers', 'barrier_smc,kanayama', '--observers', 'proposed',
                     '--presets', 'recommended,paper', '--switching', 'implicit,sign',
                     '--rates', '100', '--duration', '32', '--jobs', '2', '--json', str(out)])
    assert rc == 0
    table = capsys.readouterr().out
    assert '| barrier_smc/proposed/recommended/implicit/100Hz |' in table
    doc = json.loads(out.read_text())
    keys = {'name', 'controller', 'observer', 'preset', 'switching', 'rate_hz', 't_c',
            'max_abs_e_pre', 'max_abs_e_post', 'recovery_s', 'max_abs_f_tilde',
            'rms_f_tilde', 'tv_v', 'tv_omega', 'gain_caps', 'barrier_exits', 'diverged',
            'theta_d'}
    assert len(doc['runs']) == 5
    for r in doc['runs']:
        assert keys <= set(r)
    by = {r['name']: r for r in doc['runs']}
    assert by['barrier_smc/proposed/paper/sign/100Hz']['diverged'] is True
    assert by['barrier_smc/proposed/recommended/implicit/100Hz']['diverged'] is False


def test_a_zoo_column_sets_the_law_s_parameters(capsys):
    from btsmc_ros import zoo
    assert zoo.column('real_robot@control.k_p=2;progress.enable=false') == (
        'real_robot', {'control.k_p': 2.0, 'progress.enable': False})
    assert zoo.column('real_robot@observer.load_z=[2 1 0.5]') == (
        'real_robot', {'observer.load_z': [2.0, 1.0, 0.5]})
    for bad in ('nope', 'real_robot@control.nope=1'):
        with pytest.raises(ValueError):
            zoo.column(bad)
    run = {'name': 'x', 'effect': 'all', 'rate_hz': 50.0, 'reference': 'circle',
           'disturbance': 'push', 'seed': 0}
    err = {c: zoo.run_one({**run, 'controller': c})['max_error_m']
           for c in ('real_robot', 'real_robot@control.k_p=1.5', 'real_robot@control.k_p=3')}
    assert err['real_robot@control.k_p=1.5'] == err['real_robot']  # the preset's own value
    assert err['real_robot@control.k_p=3'] != err['real_robot']
    # The table shows every column asked for, the parameterized ones after the zoo's own.
    recs = [{**zoo.run_one({**run, 'controller': c}), 'controller': c}
            for c in ('real_robot@control.k_p=3', 'real_robot')]
    header = next(line for line in zoo.markdown(recs).splitlines() if line.startswith('| effect'))
    assert header.endswith('| real_robot | real_robot@control.k_p=3 |'), header
    # btsmc-bench refuses an unknown one with its name, before running anything.
    with pytest.raises(SystemExit):
        bench.main(['--zoo', '--controllers', 'real_robot@control.k_q=2'])
    assert 'no parameter control.k_q' in capsys.readouterr().err


def test_a_zoo_window_takes_the_errors_where_it_says(capsys):
    from btsmc_ros import zoo
    last = zoo.plan(effects=('all',), rates=(50.0,), references=('circle',),
                    disturbances=('push',), controllers=('kanayama_i',))[0]
    onset = zoo.plan(effects=('all',), rates=(50.0,), references=('circle',),
                     disturbances=('push',), controllers=('kanayama_i',), window=(9.0, 17.0))[0]
    assert onset['window_s'] == [9.0, 17.0] and 'window_s' not in last
    a, b = zoo.run_one(last), zoo.run_one(onset)
    # The push starts at 10 s: its transient is many times what is left over the last 10 s.
    assert b['max_error_m'] > 5.0 * a['max_error_m']
    assert 'over [9, 17) s, mm' in zoo.markdown([b]) and 'last 10 s' in zoo.markdown([a])
    with pytest.raises(SystemExit):
        bench.main(['--zoo', '--window', '17,9'])
    assert '--window' in capsys.readouterr().err


def test_zoo_from_json_renders_runs_written_before_against_every_baseline_form(
        tmp_path, capsys):
    # Two runs' JSON merged: the later file's run of the same name replaces the earlier one,
    # --controllers keeps those columns, and the targets take the strongest baseline column
    # of any form (a kanayama_i variant counts as kanayama_i does).
    base = ['--zoo', '--effects', 'all', '--rates', '50', '--references', 'circle',
            '--disturbances', 'none', '--seeds', '1', '--jobs', '1']
    a, b = tmp_path / 'a.json', tmp_path / 'b.json'
    assert bench.main(base + ['--controllers', 'real_robot,kanayama_i', '--json', str(a)]) == 0
    assert bench.main(base + ['--controllers', 'kanayama_i@control.i_state=measured',
                              '--json', str(b)]) == 0
    capsys.readouterr()
    runs_a, runs_b = (json.loads(p.read_text())['runs'] for p in (a, b))
    err = {r['controller']: r['max_error_m'] for r in runs_a + runs_b}
    # A doctored copy of a's integral action (1 m off): read after a it replaces a's run,
    # and the measured form from b is the strongest baseline left; read before, a's wins.
    doctored = json.loads(a.read_text())
    for r in doctored['runs']:
        if r['controller'] == 'kanayama_i':
            r['max_error_m'] = 1.0
    c = tmp_path / 'c.json'
    c.write_text(json.dumps(doctored))

    def target(files):
        assert bench.main(['--zoo', '--from-json', files]) == 0
        out = capsys.readouterr().out
        assert 'Robot zoo, 3 runs from' in out
        return next(line for line in out.splitlines()
                    if line.startswith('- all/50 Hz/circle/none'))
    measured = 'kanayama_i@control.i_state=measured'
    assert f'against {measured} {1000 * err[measured]:.1f} mm' in target(f'{a},{c},{b}')
    strongest = min(('kanayama_i', measured), key=err.get)
    assert f'against {strongest} {1000 * err[strongest]:.1f} mm' in target(f'{c},{a},{b}')
    assert bench.main(['--zoo', '--from-json', f'{a},{b}', '--controllers',
                       'real_robot,kanayama_i']) == 0
    out = capsys.readouterr().out
    assert 'Robot zoo, 2 runs from' in out and 'i_state=measured' not in out
