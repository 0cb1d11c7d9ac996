"""Leaving loopback, without the network: `cpsnav certs` (a CA and one certificate per name,
keys 0600, nothing replaced without --overwrite), the rule that refuses plain links off
loopback, and the access-control policy `cpsnav deploy acl` derives from the graph. The same
files on real Zenoh sessions: tests/test_deploy_zenoh.py."""

import json
import stat
from pathlib import Path

import pytest
import zenoh
from cryptography import x509
from cryptography.x509.oid import NameOID

import cpsnav
from cpsnav.cli import main
from cpsnav.deploy.certs import make_certs
from cpsnav.deploy.tls import check_secure, is_loopback, load_policy, tls_settings
from cpsnav.errors import ConfigError
from cpsnav.nodes import resolve_graph
from cpsnav.runtime.acl import acl_policy

ROOT = Path(__file__).resolve().parents[1]
FIG20 = ROOT / "configs/paper/fig20_burst_loss.yaml"
NODES = ["sensor", "guidance", "controller", "plant", "monitor"]


def _cert(path: Path) -> x509.Certificate:
    return x509.load_pem_x509_certificate(path.read_bytes())


def _sans(cert: x509.Certificate) -> list[str]:
    ext = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    return [str(n.value) for n in ext]


def test_certs_of_a_scenario_name_every_node_the_router_and_the_launcher(tmp_path):
    out = tmp_path / "certs"
    assert main(["certs", str(out), "--config", str(FIG20), "--router-san", "10.0.0.1",
                 "--router-san", "router.lan"]) == 0
    names = [*NODES, "router", "launcher"]
    assert sorted(p.name for p in out.iterdir()) == sorted(
        ["ca.pem", "ca.key", *(f"{n}.{x}" for n in names for x in ("pem", "key"))])
    assert stat.S_IMODE(out.stat().st_mode) == 0o700
    for key in out.glob("*.key"):
        assert stat.S_IMODE(key.stat().st_mode) == 0o600, key
    ca = _cert(out / "ca.pem")
    assert ca.extensions.get_extension_for_class(x509.BasicConstraints).value.ca
    for name in names:
        cert = _cert(out / f"{name}.pem")
        assert cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value == name
        assert cert.issuer == ca.subject
        cert.verify_directly_issued_by(ca)
        assert not cert.extensions.get_extension_for_class(x509.BasicConstraints).value.ca
        assert _sans(cert) == ([name, "10.0.0.1", "router.lan"] if name == "router"
                               else [name])
    assert not list(out.glob(".*")), "a temporary file was left behind"


def test_certs_never_replace_without_overwrite(tmp_path, capsys):
    out = tmp_path / "certs"
    make_certs(out, ["sensor"])
    ca, sensor = (out / "ca.pem").read_bytes(), (out / "sensor.pem").read_bytes()
    assert main(["certs", str(out), "--names", "sensor"]) == 2
    assert "sensor.pem exists: pass --overwrite" in capsys.readouterr().err
    assert (out / "sensor.pem").read_bytes() == sensor
    # a name added later is signed by the existing authority, which is kept
    assert main(["certs", str(out), "--names", "plant"]) == 0
    assert (out / "ca.pem").read_bytes() == ca
    _cert(out / "plant.pem").verify_directly_issued_by(_cert(out / "ca.pem"))
    assert main(["certs", str(out), "--names", "sensor", "--overwrite"]) == 0
    assert (out / "ca.pem").read_bytes() != ca
    _cert(out / "sensor.pem").verify_directly_issued_by(_cert(out / "ca.pem"))


@pytest.mark.parametrize("argv, message", [
    (["--names", "a/b"], "certificate name 'a/b'"),
    (["--names", "ca"], "certificate name 'ca'"),
    (["--names", "router", "--router-san", "not a host"], "'not a host': not an IP"),
    (["--names", "sensor", "--router-san", "10.0.0.1"], "no certificate for 'router'"),
    (["--names", "sensor", "--days", "0"], "--days 0"),
])
def test_bad_certificate_requests_exit_2_and_write_nothing(tmp_path, capsys, argv, message):
    out = tmp_path / "certs"
    assert main(["certs", str(out), *argv]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


# --- the rule: nothing leaves loopback in plain text ------------------------------------------


@pytest.mark.parametrize("ep", ["tcp/127.0.0.1:7447", "udp/127.0.0.5:7447", "tcp/[::1]:7447",
                                "tcp/localhost:7447", "unixsock-stream//tmp/z.sock",
                                "tcp/127.0.0.1:7447?iface=lo"])
def test_loopback_endpoints_need_nothing(ep):
    assert is_loopback(ep)
    check_secure([ep], tls=False, insecure=False)


@pytest.mark.parametrize("ep", ["tcp/10.0.0.1:7447", "udp/192.168.1.2:7447", "tcp/[::]:7447",
                                "tcp/0.0.0.0:7447", "tcp/robot.lan:7447", "ws/10.0.0.1:80"])
def test_plain_links_off_loopback_are_refused_unless_insecure(ep):
    for tls in (False, True):  # certificates do not encrypt a tcp/ link
        with pytest.raises(ConfigError, match="refusing a plain .* off loopback") as e:
            check_secure(["tcp/127.0.0.1:1", ep], tls=tls, insecure=False)
        assert "\n" not in str(e.value) and ep in str(e.value)
        check_secure([ep], tls=tls, insecure=True)


@pytest.mark.parametrize("ep", ["tls/10.0.0.1:7447", "tls/127.0.0.1:7447", "quic/[::]:7447"])
def test_tls_endpoints_need_certificates(ep):
    check_secure([ep], tls=True, insecure=False)
    for insecure in (False, True):
        with pytest.raises(ConfigError, match="needs certificates"):
            check_secure([ep], tls=False, insecure=insecure)


def test_an_endpoint_without_a_protocol_is_an_error():
    with pytest.raises(ConfigError, match="expected PROTOCOL/ADDRESS"):
        check_secure(["10.0.0.1:7447"], tls=True, insecure=True)


def test_tls_settings_name_the_files_and_demand_a_certificate(tmp_path):
    make_certs(tmp_path, ["sensor"])
    settings = {k.removeprefix("transport/link/tls/"): json.loads(v)
                for k, v in tls_settings(tmp_path, "sensor")}
    assert settings["root_ca_certificate"] == str(tmp_path / "ca.pem")
    assert settings["connect_certificate"] == settings["listen_certificate"] == str(
        tmp_path / "sensor.pem")
    assert settings["enable_mtls"] is True and settings["verify_name_on_connect"] is True
    with pytest.raises(ConfigError, match="no plant.pem"):
        tls_settings(tmp_path, "plant")


# --- the access-control policy ----------------------------------------------------------------


def _allowed(policy: dict, subject: str, flow: str, message: str) -> set[str]:
    rules = {r["id"]: r for r in policy["rules"]}
    (mine,) = [p for p in policy["policies"] if p["subjects"] == [subject]]
    return {k for rid in mine["rules"] for k in rules[rid]["key_exprs"]
            if flow in rules[rid]["flows"] and message in rules[rid]["messages"]}


def test_the_policy_gives_each_node_its_own_keys_and_its_inputs():
    policy = acl_policy(resolve_graph(cpsnav.load_scenario(FIG20)), "cpsnav/run1")
    assert policy["enabled"] and policy["default_permission"] == "deny"
    assert all(r["permission"] == "allow" for r in policy["rules"])
    assert policy["subjects"] == [{"id": n, "cert_common_names": [n]}
                                  for n in [*NODES, "launcher"]]
    p = "cpsnav/run1"
    assert _allowed(policy, "controller", "ingress", "put") == {
        f"{p}/out/controller/{leaf}" for leaf in ("cmd", "reference", "batch", "bulk", "report")
    } | {f"{p}/probe/controller/batch", f"{p}/probe/controller/bulk"}
    # the controller is fed by the guidance (desired) and the plant (odom)
    inputs = {f"{p}/in/controller/**"} | {f"{p}/{kind}/{up}/{s}" for kind in ("out", "probe")
                                          for up in ("guidance", "plant")
                                          for s in ("batch", "bulk")}
    assert _allowed(policy, "controller", "ingress", "declare_subscriber") == inputs
    assert _allowed(policy, "controller", "egress", "put") == inputs
    assert _allowed(policy, "controller", "ingress", "liveliness_token") == {
        f"{p}/alive/controller", f"{p}/config/controller/*"}
    assert _allowed(policy, "controller", "ingress", "declare_liveliness_subscriber") == {
        f"{p}/alive/*"}
    assert _allowed(policy, "launcher", "ingress", "put") == {f"{p}/in/**"}
    assert _allowed(policy, "launcher", "egress", "put") == {f"{p}/out/**"}
    assert _allowed(policy, "launcher", "ingress", "liveliness_token") == {
        f"{p}/alive/hub", f"{p}/alive/recorder"}
    assert _allowed(policy, "launcher", "ingress", "declare_liveliness_subscriber") == {
        f"{p}/alive/*", f"{p}/config/*/*"}
    for name in [*NODES, "launcher"]:  # told of every subscription; no queryables, no queries
        assert _allowed(policy, name, "egress", "declare_subscriber") == {f"{p}/**"}
        for message in ("query", "declare_queryable"):
            assert not _allowed(policy, name, "ingress", message)


def test_deploy_acl_writes_a_zenoh_config_file(tmp_path, capsys):
    out = tmp_path / "acl.json5"
    assert main(["deploy", "acl", str(FIG20), "--out", str(out)]) == 0
    policy = load_policy(out)
    assert policy == acl_policy(resolve_graph(cpsnav.load_scenario(FIG20)))
    assert "cpsnav/*/out/sensor/frame" in json.dumps(policy)
    loaded = json.loads(zenoh.Config.from_file(str(out)).get_json("access_control"))
    assert [r["id"] for r in loaded["rules"]] == [r["id"] for r in policy["rules"]]
    assert loaded["default_permission"] == "deny"
    assert main(["deploy", "acl", str(FIG20), "--prefix", "other/x"]) == 2
    assert "--prefix 'other/x'" in capsys.readouterr().err


def test_a_node_named_like_a_deployment_certificate_is_refused(tmp_path, capsys):
    renamed = tmp_path / "renamed.yaml"
    config = cpsnav.load_scenario(FIG20).model_dump(by_alias=True, mode="json")
    nodes = config["graph"]["nodes"]
    nodes["launcher"] = nodes.pop("monitor")
    config["graph"]["edges"] = [
        {**e, "from": e["from"].replace("monitor.", "launcher."),
         "to": e["to"].replace("monitor.", "launcher.")} for e in config["graph"]["edges"]]
    renamed.write_text(json.dumps(config))
    assert main(["deploy", "acl", str(renamed)]) == 2
    assert "node name 'launcher' is the name of a deployment certificate" in (
        capsys.readouterr().err)
    assert main(["certs", str(tmp_path / "c"), "--config", str(renamed)]) == 2
    assert not (tmp_path / "c").exists()
