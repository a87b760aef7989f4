#!/usr/bin/env bash
# Make an SROS2 keystore for a lab with openssl alone (no ROS needed on the machine that runs it).
#
# For a security-enabled ROS 2 install only: the Fast DDS in the PyPI wheels is built without DDS
# Security, so our own commands refuse ROS_SECURITY_ENABLE=true (docs/DEPLOYMENT.md).
#
# Usage: bash scripts/sros2_keystore.sh KEYSTORE --robots N [--domain D] [--days DAYS]
#
# Layout (as `ros2 security create_keystore` + `create_enclave` make it):
#   KEYSTORE/public/ca.cert.pem, identity_ca.cert.pem, permissions_ca.cert.pem (one CA, prime256v1)
#   KEYSTORE/private/ca.key.pem (keep it off the robots)
#   KEYSTORE/enclaves/governance.xml, governance.p7s (signed: encrypted discovery, signed traffic)
#   KEYSTORE/enclaves/<enclave>/{cert.pem,key.pem,governance.p7s,identity_ca.cert.pem,
#                                permissions_ca.cert.pem,permissions.xml,permissions.p7s}
# Enclaves: /workstation (may publish and subscribe everything) and /robot_<k> (may publish only
# under its own namespace /robot_<k> plus rosout and parameter events; may subscribe everything).
# Copy KEYSTORE/public, KEYSTORE/enclaves/governance.* and KEYSTORE/enclaves/robot_<k> to robot k,
# then run it with ROS_SECURITY_KEYSTORE=..., ROS_SECURITY_ENABLE=true,
# ROS_SECURITY_STRATEGY=Enforce and `--ros-args --enclave /robot_<k>`. Idempotent: existing keys
# and certificates are kept; missing ones are made.
set -euo pipefail

die() { echo "sros2_keystore.sh: error: $*" >&2; exit 2; }
[ $# -ge 1 ] || die "usage: sros2_keystore.sh KEYSTORE --robots N [--domain D] [--days DAYS]"
KS="$1"; shift
ROBOTS=""; DOMAIN=0; DAYS=3650
while [ $# -gt 0 ]; do
    case "$1" in
        --robots) ROBOTS="${2:-}"; shift 2 ;;
        --domain) DOMAIN="${2:-}"; shift 2 ;;
        --days) DAYS="${2:-}"; shift 2 ;;
        *) die "unknown argument: $1" ;;
    esac
done
[[ "$ROBOTS" =~ ^[0-9]+$ ]] && [ "$ROBOTS" -ge 1 ] && [ "$ROBOTS" -le 1000 ] || die "--robots must be 1..1000, got '$ROBOTS'"
[[ "$DOMAIN" =~ ^[0-9]+$ ]] && [ "$DOMAIN" -le 232 ] || die "--domain must be 0..232, got '$DOMAIN'"
[[ "$DAYS" =~ ^[0-9]+$ ]] && [ "$DAYS" -ge 1 ] || die "--days must be a positive integer, got '$DAYS'"
command -v openssl >/dev/null || die "openssl is not installed (apt-get install openssl)"

mkdir -p "$KS/public" "$KS/private" "$KS/enclaves"
chmod 700 "$KS/private"
CA_KEY="$KS/private/ca.key.pem"
CA_CERT="$KS/public/ca.cert.pem"
if [ ! -f "$CA_KEY" ]; then
    openssl ecparam -name prime256v1 -genkey -noout -out "$CA_KEY"
    chmod 600 "$CA_KEY"
fi
if [ ! -f "$CA_CERT" ]; then
    openssl req -new -x509 -key "$CA_KEY" -out "$CA_CERT" -days "$DAYS" -sha256 -subj "/CN=ld_flocking_lab_ca" \
        -addext "basicConstraints=critical,CA:true"
fi
for link in identity_ca permissions_ca; do
    [ -e "$KS/public/$link.cert.pem" ] || ln -s ca.cert.pem "$KS/public/$link.cert.pem"
done

NOT_BEFORE="$(date -u +%Y-%m-%dT%H:%M:%S)"
NOT_AFTER="$(date -u -d "+$DAYS days" +%Y-%m-%dT%H:%M:%S)"
XMLNS='xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"'
GOV="$KS/enclaves/governance.xml"
if [ ! -f "$GOV" ]; then
    cat > "$GOV" <<XML
<?xml version="1.0" encoding="UTF-8"?>
<dds $XMLNS xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_governance.xsd">
  <domain_access_rules>
    <domain_rule>
      <domains><id>$DOMAIN</id></domains>
      <allow_unauthenticated_participants>false</allow_unauthenticated_participants>
      <enable_join_access_control>true</enable_join_access_control>
      <discovery_protection_kind>ENCRYPT</discovery_protection_kind>
      <liveliness_protection_kind>ENCRYPT</liveliness_protection_kind>
      <rtps_protection_kind>SIGN</rtps_protection_kind>
      <topic_access_rules>
        <topic_rule>
          <topic_expression>*</topic_expression>
          <enable_discovery_protection>true</enable_discovery_protection>
          <enable_liveliness_protection>true</enable_liveliness_protection>
          <enable_read_access_control>true</enable_read_access_control>
          <enable_write_access_control>true</enable_write_access_control>
          <metadata_protection_kind>ENCRYPT</metadata_protection_kind>
          <data_protection_kind>ENCRYPT</data_protection_kind>
        </topic_rule>
      </topic_access_rules>
    </domain_rule>
  </domain_access_rules>
</dds>
XML
fi
sign() {  # sign XML file $1 into $2 with the CA (S/MIME, as SROS2 does)
    [ -f "$2" ] && [ "$2" -nt "$1" ] && return 0
    openssl smime -sign -text -in "$1" -out "$2" -signer "$CA_CERT" -inkey "$CA_KEY"
}
sign "$GOV" "$KS/enclaves/governance.p7s"

topics() {  # topic XML lines for the DDS topic names given
    for t in "$@"; do printf '            <topic>%s</topic>\n' "$t"; done
}
enclave() {  # make enclave $1 (e.g. /robot_3) whose publications are the DDS topics in $2 (space-separated)
    local name="$1" publish="$2" dir="$KS/enclaves${1}"
    mkdir -p "$dir"
    if [ ! -f "$dir/key.pem" ]; then
        openssl ecparam -name prime256v1 -genkey -noout -out "$dir/key.pem"
        chmod 600 "$dir/key.pem"
    fi
    if [ ! -f "$dir/cert.pem" ]; then
        openssl req -new -key "$dir/key.pem" -subj "/CN=${name//\//\\/}" -out "$dir/req.csr"
        openssl x509 -req -in "$dir/req.csr" -CA "$CA_CERT" -CAkey "$CA_KEY" -CAcreateserial \
            -CAserial "$KS/private/ca.srl" -out "$dir/cert.pem" -days "$DAYS" -sha256 2>/dev/null
        rm -f "$dir/req.csr"
    fi
    ln -sf "$(realpath --relative-to="$dir" "$KS/enclaves/governance.p7s")" "$dir/governance.p7s"
    ln -sf "$(realpath --relative-to="$dir" "$CA_CERT")" "$dir/identity_ca.cert.pem"
    ln -sf "$(realpath --relative-to="$dir" "$CA_CERT")" "$dir/permissions_ca.cert.pem"
    cat > "$dir/permissions.xml.new" <<XML
<?xml version="1.0" encoding="UTF-8"?>
<dds $XMLNS xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_permissions.xsd">
  <permissions>
    <grant name="$name">
      <subject_name>CN=$name</subject_name>
      <validity><not_before>$NOT_BEFORE</not_before><not_after>$NOT_AFTER</not_after></validity>
      <allow_rule>
        <domains><id>$DOMAIN</id></domains>
        <publish>
          <topics>
$(IFS=' ' read -ra names <<<"$publish"; topics "${names[@]}")
          </topics>
        </publish>
        <subscribe>
          <topics>
$(topics '*')
          </topics>
        </subscribe>
      </allow_rule>
      <default>DENY</default>
    </grant>
  </permissions>
</dds>
XML
    # Keep the old file (and its signature) when nothing but the validity dates would change.
    if [ -f "$dir/permissions.xml" ] && diff -q <(grep -v '<validity>' "$dir/permissions.xml") \
            <(grep -v '<validity>' "$dir/permissions.xml.new") >/dev/null; then
        rm -f "$dir/permissions.xml.new"
    else
        mv "$dir/permissions.xml.new" "$dir/permissions.xml"
    fi
    sign "$dir/permissions.xml" "$dir/permissions.p7s"
}

enclave /workstation '*'
for ((k = 0; k < ROBOTS; k++)); do
    # DDS names: rt/ topics, rr/ service replies (the node answers its parameter services).
    enclave "/robot_$k" "rt/robot_$k/* rr/robot_$k/* rt/rosout rt/parameter_events"
done
echo "sros2_keystore.sh: keystore $KS: CA, governance, enclaves /workstation and /robot_0../robot_$((ROBOTS - 1))" >&2
