#!/usr/bin/env bash
# pn4d's DDS Security PKI (docs/design/security.md): a CA, an identity per
# participant (service replicas, robots, operators), and the governance and
# permissions documents, S/MIME-signed with `openssl smime` as DDS Security
# (and ROS 2's SROS2) expects. No cryptography of our own: openssl does it.
#
#   scripts/pki.sh DIR [options] [NAME:ROLE[+ROLE]...]
#
# Roles: service (labels, telemetry, batch replies, fleet membership and
# state), robot (frames, its own PointCloud2 topics rt/NAME/*, labels),
# operator (batch requests, telemetry, labels). Without NAME:ROLE arguments:
#   pn4d-serve:service replica-0:service replica-1:service replica-2:service
#   robot-1:robot robot-2:robot operator:operator loadgen:robot+operator
#
# Options:
#   --days N                 identity and permissions validity (365)
#   --frames-protection K    frames' data protection: encrypt, sign or none
#                            (encrypt; measured in docs/design/security.md)
#   --domains MIN-MAX        DDS domain ids the documents cover (0-232)
#   --test-cases             also the refusal cases the security tests use,
#                            under DIR/test/ (a second CA, an expired
#                            identity, permissions signed by another CA, a
#                            byte-edited permissions document, a governance
#                            that skips local checks)
#
# Layout (what `--security DIR --identity NAME` reads, docs/design/security.md):
#   DIR/ca/ca.key.pem                  the CA's key: keep it offline
#   DIR/identity_ca.cert.pem           trust anchor for identities
#   DIR/permissions_ca.cert.pem        trust anchor for the signed documents
#   DIR/governance.xml, governance.p7s
#   DIR/identities/NAME/{cert.pem,key.pem,permissions.xml,permissions.p7s}
#
# Idempotent: an existing CA and existing keys are kept; certificates are
# re-issued only when missing or within 30 days of expiry; the documents are
# re-signed each run (so an edit of the roles takes effect). Rotation and
# revocation: docs/design/security.md.
set -euo pipefail

usage() { sed -n '2,32p' "$0" | sed 's/^# \{0,1\}//' >&2; exit 2; }
die() { echo "pki.sh: $*" >&2; exit 2; }

[ $# -ge 1 ] || usage
case "$1" in -h|--help) usage ;; esac
dir=$1; shift
days=365
frames_protection=encrypt
domain_min=0; domain_max=232
test_cases=0
specs=()
while [ $# -gt 0 ]; do
  case "$1" in
    --days) [ $# -ge 2 ] || die "--days needs a number"; days=$2; shift 2 ;;
    --frames-protection) [ $# -ge 2 ] || die "--frames-protection needs encrypt, sign or none"
      frames_protection=$2; shift 2 ;;
    --domains) [ $# -ge 2 ] || die "--domains needs MIN-MAX"
      domain_min=${2%-*}; domain_max=${2#*-}; shift 2 ;;
    --test-cases) test_cases=1; shift ;;
    -h|--help) usage ;;
    -*) die "unknown option '$1' (see --help)" ;;
    *) specs+=("$1"); shift ;;
  esac
done
[[ "$days" =~ ^[0-9]+$ && "$days" -ge 1 ]] || die "--days '$days': expected a whole number of days >= 1"
case "$frames_protection" in encrypt|sign|none) ;; *)
  die "--frames-protection '$frames_protection': expected encrypt, sign or none" ;; esac
[[ "$domain_min" =~ ^[0-9]+$ && "$domain_max" =~ ^[0-9]+$ && "$domain_min" -le "$domain_max" &&
   "$domain_max" -le 232 ]] || die "--domains '$domain_min-$domain_max': expected MIN-MAX within 0-232"
if [ ${#specs[@]} -eq 0 ]; then
  specs=(pn4d-serve:service replica-0:service replica-1:service replica-2:service
         robot-1:robot robot-2:robot operator:operator loadgen:robot+operator)
fi
command -v openssl >/dev/null || die "openssl not found (scripts/install-deps.sh installs it)"

mkdir -p "$dir"
dir=$(cd "$dir" && pwd)
umask 077

# --- certificates ---------------------------------------------------------

# make_ca CA_DIR SUBJECT: a self-signed EC P-256 CA, kept if present.
make_ca() {
  local d=$1 subject=$2
  mkdir -p "$d"
  [ -s "$d/ca.key.pem" ] || openssl ecparam -name prime256v1 -genkey -noout -out "$d/ca.key.pem"
  # Valid from five years back: a certificate dated in the past (a robot
  # whose clock lags, the expired test case) must chain to a CA valid then.
  [ -s "$d/ca.cert.pem" ] || sign_cert "$d" "$d" "$subject" "$(utc "-5 years")" "$(utc "+10 years")" ca
}

# issue CA_DIR OUT_DIR CN START END: key (kept) and a certificate for CN,
# valid START..END (openssl ca dates, YYYYMMDDHHMMSSZ), re-issued when
# missing or within 30 days of its end.
issue() {
  local ca=$1 out=$2 cn=$3 start=$4 end=$5
  mkdir -p "$out"
  [ -s "$out/key.pem" ] || openssl ecparam -name prime256v1 -genkey -noout -out "$out/key.pem"
  if [ -s "$out/cert.pem" ] && openssl x509 -in "$out/cert.pem" -noout -checkend 2592000 >/dev/null &&
     openssl verify -CAfile "$ca/ca.cert.pem" "$out/cert.pem" >/dev/null 2>&1; then
    return
  fi
  sign_cert "$ca" "$out" "/CN=$cn" "$start" "$end" leaf
}

# sign_cert CA_DIR OUT_DIR SUBJECT START END leaf|ca: OUT_DIR/cert.pem from
# OUT_DIR/key.pem, or for "ca" the self-signed CA_DIR/ca.cert.pem.
sign_cert() {
  local ca=$1 out=$2 subject=$3 start=$4 end=$5 kind=$6
  local db; db=$(mktemp -d)
  : > "$db/index.txt"
  openssl rand -hex 16 > "$db/serial"
  cat > "$db/ca.cnf" <<EOF
[ca]
default_ca = pn4d
[pn4d]
database = $db/index.txt
new_certs_dir = $db
serial = $db/serial
certificate = $ca/ca.cert.pem
private_key = $ca/ca.key.pem
default_md = sha256
policy = any
unique_subject = no
copy_extensions = none
x509_extensions = leaf
[any]
commonName = supplied
[leaf]
basicConstraints = critical,CA:FALSE
keyUsage = critical,digitalSignature,keyAgreement
[ca_ext]
basicConstraints = critical,CA:TRUE
keyUsage = critical,keyCertSign,cRLSign,digitalSignature
EOF
  if [ "$kind" = ca ]; then
    openssl req -new -sha256 -key "$ca/ca.key.pem" -subj "$subject" -out "$db/req.pem"
    openssl ca -batch -notext -selfsign -config "$db/ca.cnf" -keyfile "$ca/ca.key.pem" \
      -extensions ca_ext -startdate "$start" -enddate "$end" -in "$db/req.pem" \
      -out "$ca/ca.cert.pem" 2>"$db/err" || { cat "$db/err" >&2; die "cannot make the CA $subject"; }
  else
    openssl req -new -sha256 -key "$out/key.pem" -subj "$subject" -out "$db/req.pem"
    openssl ca -batch -notext -config "$db/ca.cnf" -startdate "$start" -enddate "$end" \
      -in "$db/req.pem" -out "$out/cert.pem" 2>"$db/err" ||
      { cat "$db/err" >&2; die "cannot issue $subject"; }
  fi
  rm -rf "$db"
}

utc() { date -u -d "$1" +%Y%m%d%H%M%SZ; }
iso() { date -u -d "$1" +%Y-%m-%dT%H:%M:%S; }

# --- documents ------------------------------------------------------------

# Every topic in both spellings: native, and under ROS 2 naming (rt/ prefix).
topics() { local t; for t in "$@"; do echo "<topic>$t</topic><topic>rt/$t</topic>"; done; }

# protection KIND -> the governance's word for it
protection() { case "$1" in encrypt) echo ENCRYPT ;; sign) echo SIGN ;; none) echo NONE ;; esac; }

# topic_rule EXPRESSION METADATA DATA WRITE_CHECK
topic_rule() {
  cat <<EOF
        <topic_rule>
          <topic_expression>$1</topic_expression>
          <enable_discovery_protection>true</enable_discovery_protection>
          <enable_liveliness_protection>true</enable_liveliness_protection>
          <enable_read_access_control>true</enable_read_access_control>
          <enable_write_access_control>${4:-true}</enable_write_access_control>
          <metadata_protection_kind>$2</metadata_protection_kind>
          <data_protection_kind>$3</data_protection_kind>
        </topic_rule>
EOF
}

# governance OUT [lax]: the domain rule. "lax" turns write access control
# off for the service-only topics: a test stand-in for a robot whose DDS
# stack skips its local checks, so that the remote checks are what refuse.
governance() {
  local out=$1 lax=${2:-} fp; fp=$(protection "$frames_protection")
  local service_write=true; [ -z "$lax" ] || service_write=false
  {
    cat <<EOF
<?xml version="1.0" encoding="UTF-8"?>
<!-- pn4d governance, made by scripts/pki.sh; rationale: docs/design/security.md -->
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
     xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_governance.xsd">
  <domain_access_rules>
    <domain_rule>
      <domains><id_range><min>$domain_min</min><max>$domain_max</max></id_range></domains>
      <allow_unauthenticated_participants>false</allow_unauthenticated_participants>
      <enable_join_access_control>true</enable_join_access_control>
      <discovery_protection_kind>ENCRYPT</discovery_protection_kind>
      <liveliness_protection_kind>ENCRYPT</liveliness_protection_kind>
      <rtps_protection_kind>NONE</rtps_protection_kind>
      <topic_access_rules>
EOF
    # Frames: the large samples. Their submessages are not protected on top
    # of the payload (that would transform each frame twice).
    topic_rule "pn4d/frames" NONE "$fp"
    topic_rule "rt/pn4d/frames" NONE "$fp"
    local t
    for t in pn4d/labels pn4d/telemetry pn4d/batch/reply pn4d/replicas pn4d/fleet/state; do
      topic_rule "$t" ENCRYPT ENCRYPT "$service_write"
      topic_rule "rt/$t" ENCRYPT ENCRYPT "$service_write"
    done
    topic_rule "pn4d/batch/request" ENCRYPT ENCRYPT
    topic_rule "rt/pn4d/batch/request" ENCRYPT ENCRYPT
    # Everything else under rt/: robots' PointCloud2 topics.
    topic_rule "rt/*" NONE "$fp"
    cat <<EOF
      </topic_access_rules>
    </domain_rule>
  </domain_access_rules>
</dds>
EOF
  } > "$out"
}

# grant NAME ROLES NOT_BEFORE NOT_AFTER: one <grant> for identity NAME.
grant() {
  local name=$1 roles=$2 from=$3 to=$4 pub="" sub="" role
  for role in ${roles//+/ }; do
    case "$role" in
      service)
        pub+=$(topics pn4d/labels pn4d/telemetry pn4d/batch/reply pn4d/replicas pn4d/fleet/state)
        sub+=$(topics pn4d/frames pn4d/batch/request pn4d/replicas pn4d/fleet/state)
        sub+="<topic>rt/*</topic>" ;;
      robot)
        pub+=$(topics pn4d/frames)"<topic>rt/$name/*</topic>"
        sub+=$(topics pn4d/labels) ;;
      operator)
        pub+=$(topics pn4d/batch/request)
        sub+=$(topics pn4d/batch/reply pn4d/telemetry pn4d/labels) ;;
      *) die "identity '$name': role '$role', expected service, robot or operator" ;;
    esac
  done
  cat <<EOF
    <grant name="$name">
      <subject_name>CN=$name</subject_name>
      <validity><not_before>$from</not_before><not_after>$to</not_after></validity>
      <allow_rule>
        <domains><id_range><min>$domain_min</min><max>$domain_max</max></id_range></domains>
        <publish><topics>$pub</topics></publish>
        <subscribe><topics>$sub</topics></subscribe>
      </allow_rule>
      <default>DENY</default>
    </grant>
EOF
}

# permissions OUT NAME ROLES [NOT_BEFORE NOT_AFTER]
permissions() {
  local out=$1 name=$2 roles=$3 from=${4:-$(iso "-1 day")} to=${5:-$(iso "+$days days")}
  {
    cat <<EOF
<?xml version="1.0" encoding="UTF-8"?>
<!-- pn4d permissions for $name ($roles), made by scripts/pki.sh -->
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
     xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_permissions.xsd">
  <permissions>
EOF
    grant "$name" "$roles" "$from" "$to"
    echo "  </permissions>"
    echo "</dds>"
  } > "$out"
}

# sign CA_DIR XML P7S: S/MIME (clear-signed, text) as DDS Security reads it.
sign() {
  openssl smime -sign -text -in "$2" -out "$3" -signer "$1/ca.cert.pem" -inkey "$1/ca.key.pem"
}

# identity SEC_DIR CA_DIR NAME ROLES: certificate, key, permissions.
identity() {
  local sec=$1 ca=$2 name=$3 roles=$4 out="$1/identities/$3"
  [[ "$name" =~ ^[A-Za-z0-9._-]+$ ]] || die "identity name '$name': expected letters, digits, . _ -"
  issue "$ca" "$out" "$name" "$(utc "-1 day")" "$(utc "+$days days")"
  permissions "$out/permissions.xml" "$name" "$roles"
  sign "$ca" "$out/permissions.xml" "$out/permissions.p7s"
}

# trust SEC_DIR IDENTITY_CA_DIR PERMISSIONS_CA_DIR
trust() {
  cp "$2/ca.cert.pem" "$1/identity_ca.cert.pem"
  cp "$3/ca.cert.pem" "$1/permissions_ca.cert.pem"
}

make_ca "$dir/ca" "/CN=pn4d CA"
trust "$dir" "$dir/ca" "$dir/ca"
governance "$dir/governance.xml"
sign "$dir/ca" "$dir/governance.xml" "$dir/governance.p7s"
for spec in "${specs[@]}"; do
  [[ "$spec" == *:* ]] || die "'$spec': expected NAME:ROLE[+ROLE] (roles: service, robot, operator)"
  identity "$dir" "$dir/ca" "${spec%%:*}" "${spec#*:}"
done

if [ "$test_cases" = 1 ]; then
  t="$dir/test"
  mkdir -p "$t"
  make_ca "$t/other-ca" "/CN=pn4d other CA"
  # another-ca/: robot-1's name on a certificate from another CA, with a
  # copy of robot-1's (public, validly signed) permissions: impersonation.
  mkdir -p "$t/another-ca"
  trust "$t/another-ca" "$t/other-ca" "$dir/ca"
  cp "$dir/governance.p7s" "$t/another-ca/"
  for name in robot-1 robot-2 robot-3 robot-4 robot-5 robot-6; do
    issue "$t/other-ca" "$t/another-ca/identities/$name" $name "$(utc "-1 day")" "$(utc "+$days days")"
    permissions "$t/another-ca/identities/$name/permissions.xml" $name robot
    sign "$dir/ca" "$t/another-ca/identities/$name/permissions.xml" \
      "$t/another-ca/identities/$name/permissions.p7s"
  done
  # expired/: robot-old, issued by the CA, expired a year ago.
  mkdir -p "$t/expired"
  trust "$t/expired" "$dir/ca" "$dir/ca"
  cp "$dir/governance.p7s" "$t/expired/"
  issue "$dir/ca" "$t/expired/identities/robot-old" robot-old "$(utc "-2 years")" "$(utc "-1 year")"
  permissions "$t/expired/identities/robot-old/permissions.xml" robot-old robot "$(iso "-2 years")"
  sign "$dir/ca" "$t/expired/identities/robot-old/permissions.xml" \
    "$t/expired/identities/robot-old/permissions.p7s"
  # forged-permissions/: robot-1's real identity, with permissions that let
  # it publish labels, signed by another CA (the holder lacks the real key).
  mkdir -p "$t/forged-permissions/identities"
  trust "$t/forged-permissions" "$dir/ca" "$t/other-ca"
  governance "$t/forged-permissions/governance.xml"
  sign "$t/other-ca" "$t/forged-permissions/governance.xml" "$t/forged-permissions/governance.p7s"
  rm -rf "$t/forged-permissions/identities/robot-1"
  cp -r "$dir/identities/robot-1" "$t/forged-permissions/identities/"
  permissions "$t/forged-permissions/identities/robot-1/permissions.xml" robot-1 robot+service
  sign "$t/other-ca" "$t/forged-permissions/identities/robot-1/permissions.xml" \
    "$t/forged-permissions/identities/robot-1/permissions.p7s"
  # edited-permissions/: robot-1's signed permissions with one topic changed
  # after signing: the signature no longer verifies.
  mkdir -p "$t/edited-permissions/identities"
  trust "$t/edited-permissions" "$dir/ca" "$dir/ca"
  cp "$dir/governance.p7s" "$t/edited-permissions/"
  rm -rf "$t/edited-permissions/identities/robot-1"
  cp -r "$dir/identities/robot-1" "$t/edited-permissions/identities/"
  sed -i '0,/<topic>pn4d\/frames<\/topic>/s//<topic>pn4d\/label<\/topic>/' \
    "$t/edited-permissions/identities/robot-1/permissions.p7s"
  # lax/: robot-1 with a CA-signed governance that skips local write checks
  # on service-only topics, so that it announces writers its permissions
  # deny and the remote side must refuse them.
  mkdir -p "$t/lax/identities"
  trust "$t/lax" "$dir/ca" "$dir/ca"
  governance "$t/lax/governance.xml" lax
  sign "$dir/ca" "$t/lax/governance.xml" "$t/lax/governance.p7s"
  rm -rf "$t/lax/identities/robot-1"
  cp -r "$dir/identities/robot-1" "$t/lax/identities/"
fi

echo "pki.sh: $dir: CA, governance ($frames_protection frames), ${#specs[@]} identities" \
  "$([ "$test_cases" = 1 ] && echo '+ test cases')" >&2
