"""Leaving loopback: a CA with one certificate per node (certs), Zenoh mutual TLS and the rule
that refuses plain links off loopback (tls), and an access-control policy from the graph
(acl)."""
