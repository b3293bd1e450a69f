"""Tests of bench/aarch64.py's comparisons: two runs or two solves that agree pass, and each kind
of difference is reported, naming what differs.

    python3 -m unittest discover -s bench -p 'test_*.py'
"""

import json
import os
import shutil
import tempfile
import unittest

import aarch64

LOG_HEAD = ("t,com_x,com_y,com_vx,com_vy,cop_x,cop_y,cop_cmd_x,cop_cmd_y,left_x,left_y,"
            "left_contact,right_x,right_y,right_contact,force_x,force_y,vel_ref_x,vel_ref_y,"
            "plan_seq,plan_status")
PLANS_HEAD = ("state_seq,t_state,plan_seq,status,solve_us,nodes,qp_solves,gap,terminal_slack_m,"
              "received_t,round_trip_us,ipc_us,to_controller_us,before_solve_us,after_solve_us,"
              "to_bridge_us")


def write_run(d, footsteps, contacts, statuses, fell=False):
    """A run directory with the three files the comparison reads."""
    os.makedirs(d)
    with open(os.path.join(d, "summary.json"), "w") as f:
        json.dump({"footsteps": footsteps, "fell": fell, "fall_time_s": 1.5 if fell else None}, f)
    with open(os.path.join(d, "log.csv"), "w") as f:
        f.write(LOG_HEAD + "\n")
        for i, (l, r) in enumerate(contacts):
            f.write(f"{i / 1000:.3f},0,0,0,0,0,0,0,0,0,0.06,{l},0,-0.06,{r},0,0,0,0,0,optimal\n")
    with open(os.path.join(d, "plans.csv"), "w") as f:
        f.write(PLANS_HEAD + "\n")
        for i, s in enumerate(statuses):
            f.write(f"{i},{i / 10:.3f},{i},{s},100,1,1,0,0,0,,,,,,\n")


STEPS = [{"t": 0.4, "foot": "left", "x": 0.2195, "y": 0.06},
         {"t": 1.2, "foot": "right", "x": 0.3068, "y": -0.08}]
CONTACTS = [(1, 1), (0, 1), (0, 1), (1, 1), (1, 0)]
STATUSES = ["optimal", "optimal", "feasible"]


class CompareRuns(unittest.TestCase):
    def setUp(self):
        self.dir = tempfile.mkdtemp()
        self.native = os.path.join(self.dir, "native")
        write_run(self.native, STEPS, CONTACTS, STATUSES)

    def tearDown(self):
        shutil.rmtree(self.dir)

    def other(self, steps=STEPS, contacts=CONTACTS, statuses=STATUSES, fell=False):
        d = tempfile.mkdtemp(dir=self.dir)
        os.rmdir(d)
        write_run(d, steps, contacts, statuses, fell)
        return aarch64.compare_runs(self.native, d, 1e-9)

    def test_identical_runs_agree(self):
        problems, facts = self.other()
        self.assertEqual(problems, [])
        self.assertEqual((facts["footsteps"], facts["log_rows"], facts["plans"]), (2, 5, 3))
        self.assertTrue(facts["log_csv_identical"])
        self.assertEqual(facts["max_footstep_diff_m"], 0.0)

    def test_a_footstep_moved_beyond_the_tolerance_is_named(self):
        moved = [dict(STEPS[0]), dict(STEPS[1], y=-0.08 + 1e-8)]
        problems, facts = self.other(steps=moved)
        self.assertEqual(len(problems), 1, problems)
        self.assertIn("footstep 1 (right, t = 1.2 s)", problems[0])
        self.assertAlmostEqual(facts["max_footstep_diff_m"], 1e-8, delta=1e-12)

    def test_a_footstep_within_the_tolerance_passes(self):
        moved = [dict(STEPS[0], x=0.2195 + 1e-10), dict(STEPS[1])]
        problems, _ = self.other(steps=moved)
        self.assertEqual(problems, [])

    def test_other_foot_or_time_or_count_fails(self):
        problems, _ = self.other(steps=[dict(STEPS[0], foot="right"), STEPS[1]])
        self.assertIn("footstep 0: left at t = 0.4 s on x86-64, right", problems[0])
        problems, _ = self.other(steps=[dict(STEPS[0], t=0.5), STEPS[1]])
        self.assertIn("footstep 0", problems[0])
        problems, _ = self.other(steps=STEPS[:1])
        self.assertIn("2 footsteps on x86-64, 1 on aarch64", problems[0])

    def test_a_different_contact_row_is_named(self):
        contacts = list(CONTACTS)
        contacts[3] = (0, 1)
        problems, facts = self.other(contacts=contacts)
        self.assertEqual(len(problems), 1, problems)
        self.assertIn("contact sequence (log.csv): row 4 (t = 0.003 s)", problems[0])
        self.assertIn("1/1 on x86-64, 0/1 on aarch64", problems[0])
        self.assertFalse(facts["log_csv_identical"])

    def test_plan_statuses_and_falls_are_compared(self):
        problems, _ = self.other(statuses=["optimal", "fallback", "feasible"])
        self.assertIn("plan statuses (plans.csv): row 2", problems[0])
        problems, _ = self.other(fell=True)
        self.assertEqual(problems, ["the robot fell on aarch64 at t = 1.5 s"])


class CompareSolves(unittest.TestCase):
    def result(self, status="optimal", objective=0.275067026545581):
        return {"status": status, "objective": objective}

    def test_equal_and_close_objectives_agree(self):
        self.assertEqual(aarch64.compare_solves("a", self.result(), self.result(), 1e-9), [])
        near = self.result(objective=0.275067026545581 * (1 + 1e-12))
        self.assertEqual(aarch64.compare_solves("a", self.result(), near, 1e-9), [])

    def test_a_different_objective_or_status_is_named(self):
        far = self.result(objective=0.2750671)
        problems = aarch64.compare_solves("push/tick_00011.json", self.result(), far, 1e-9)
        self.assertEqual(len(problems), 1)
        self.assertIn("push/tick_00011.json: objective 0.275067026545581 on x86-64", problems[0])
        problems = aarch64.compare_solves("a", self.result(), self.result("feasible"), 1e-9)
        self.assertIn("status optimal on x86-64, feasible on aarch64", problems[0])

    def test_a_missing_objective_differs_from_any_number(self):
        self.assertEqual(aarch64.rel_diff(None, None), 0.0)
        self.assertEqual(aarch64.rel_diff(None, 1.0), float("inf"))
        self.assertEqual(aarch64.rel_diff(0.0, 0.0), 0.0)
        problems = aarch64.compare_solves("a", self.result(), self.result("infeasible", None),
                                          1e-9)
        self.assertEqual(len(problems), 2)


if __name__ == "__main__":
    unittest.main()
