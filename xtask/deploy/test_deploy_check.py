"""deploy_check's own tests: the real manifests pass, and each deliberately broken one fails with
the problem named (`cargo xtask deploy-check` runs these first)."""

import copy
import glob
import os
import sys
import unittest

sys.path.insert(0, os.path.dirname(__file__))
import deploy_check  # noqa: E402

ROOT = os.path.join(os.path.dirname(__file__), "..", "..")
AGONES = os.environ.get("AGONES_DIR", os.path.join(ROOT, "..", "shared", "agones"))
DEPLOY = sorted(glob.glob(os.path.join(ROOT, "deploy", "*.yaml")))


def by_kind(kind):
    for path in DEPLOY:
        for doc in deploy_check.load_docs(path):
            if doc.get("kind") == kind:
                return copy.deepcopy(doc)
    raise AssertionError(f"no {kind} in deploy/")


class DeployCheck(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.checker = deploy_check.Checker(AGONES)

    def check_fails(self, doc, needle):
        problems = self.checker.check_doc(doc)
        self.assertTrue(problems, f"accepted: {doc}")
        self.assertTrue(any(needle in p for p in problems), f"{needle!r} not in {problems}")

    def test_the_real_manifests_pass(self):
        problems, n = deploy_check.check_files(self.checker, DEPLOY)
        self.assertEqual(problems, [])
        self.assertGreaterEqual(n, 5)

    def test_the_broken_manifest_file_fails(self):
        path = os.path.join(os.path.dirname(__file__), "testdata", "broken-fleet.yaml")
        problems, _ = deploy_check.check_files(self.checker, [path])
        text = "\n".join(problems)
        self.assertIn("'replica' was unexpected", text)
        self.assertIn("5000 is greater than the maximum of 1000", text)
        self.assertIn("no Fleet nowhere", text)

    def test_fleet_errors(self):
        f = by_kind("Fleet")
        f["spec"]["template"]["spec"]["lists"]["players"]["capacity"] = "sixteen"
        self.check_fails(f, "'sixteen' is not of type 'integer'")
        f = by_kind("Fleet")
        f["spec"]["template"]["spec"]["counters"]["sessions"]["count"] = -1
        self.check_fails(f, "less than the minimum of 0")
        f = by_kind("Fleet")
        f["spec"]["scheduling"] = "Tight"
        self.check_fails(f, "'Tight' is not one of")
        # The pod template is a PodTemplateSpec, validated by the Kubernetes schemas.
        f = by_kind("Fleet")
        f["spec"]["template"]["spec"]["template"]["spec"]["containers"][0]["imagePullPolice"] = "x"
        self.check_fails(f, "imagePullPolice")

    def test_autoscaler_errors(self):
        a = by_kind("FleetAutoscaler")
        a["spec"]["policy"]["type"] = "Bufer"
        self.check_fails(a, "'Bufer' is not one of")
        a = by_kind("FleetAutoscaler")
        del a["spec"]["policy"]["buffer"]["maxReplicas"]
        self.check_fails(a, "'maxReplicas' is a required property")

    def test_allocation_errors(self):
        g = by_kind("GameServerAllocation")
        g["spec"]["selectors"][0]["lists"]["players"]["minAvaliable"] = 1
        self.check_fails(g, "'minAvaliable' was unexpected")
        g = by_kind("GameServerAllocation")
        g["spec"]["selectors"][0]["gameServerState"] = "ALLOCATED"
        self.check_fails(g, "'ALLOCATED' is not one of")
        g = by_kind("GameServerAllocation")
        g["spec"]["selectors"][0]["lists"]["players"]["minAvailable"] = "1"
        self.check_fails(g, "is not of type 'integer'")

    def test_core_and_monitoring_errors(self):
        s = by_kind("Service")
        s["spec"]["ports"][0]["port"] = "ninety-one"
        self.check_fails(s, "ninety-one")
        s = by_kind("Service")
        s["spec"]["clusterIp"] = "None"
        self.check_fails(s, "clusterIp")
        m = by_kind("PodMonitor")
        m["spec"]["podMetricsEndpoints"][0]["intervall"] = "15s"
        self.check_fails(m, "'intervall' was unexpected")
        self.check_fails({"apiVersion": "example.com/v1", "kind": "Widget", "metadata": {}}, "no schema")

    def test_cross_references(self):
        docs = [by_kind("Fleet"), by_kind("GameServerAllocation"), by_kind("Service")]
        self.assertEqual(deploy_check.cross_check(docs), [])
        docs[1]["spec"]["selectors"][0]["lists"] = {"seats": {"minAvailable": 1}}
        docs[2]["spec"]["selector"] = {"app": "other"}
        problems = "\n".join(deploy_check.cross_check(docs))
        self.assertIn("List 'seats'", problems)
        self.assertIn("selects app=other", problems)


if __name__ == "__main__":
    unittest.main()
