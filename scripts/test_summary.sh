#!/usr/bin/env bash
# Adds up the JUnit XML of catkin's run_tests (gtest, rostest) and, when given, a ctest log of the
# sanitizer build and one of the armhf build under qemu (make arm-test); prints one closing line
# "tests: N passed, N failed, N skipped" and exits non-zero on any failure or when nothing ran.
set -u
results=${1:?test_results dir}
ctest_log=${2:-}
arm_log=${3:-}
python3 - "$results" "$ctest_log" "$arm_log" <<'PY'
import glob, os, re, sys, xml.etree.ElementTree as ET
results, ctest_log, arm_log = sys.argv[1], sys.argv[2], sys.argv[3]
passed = failed = skipped = 0
failures = []
for path in sorted(glob.glob(os.path.join(results, '**', '*.xml'), recursive=True)):
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as e:
        failed += 1; failures.append(f'{path}: unreadable ({e})'); continue
    for case in root.iter('testcase'):
        if case.find('failure') is not None or case.find('error') is not None:
            failed += 1; failures.append(f"{os.path.basename(path)}: {case.get('classname')}.{case.get('name')}")
        elif case.find('skipped') is not None or case.get('status') == 'notrun':
            skipped += 1
        else:
            passed += 1
san_pass = san_fail = 0
if ctest_log:
    if not os.path.exists(ctest_log):
        failed += 1; failures.append('sanitizer build: no ctest log (build failed?)')
    else:
        text = open(ctest_log).read()
        m = re.search(r'(\d+)% tests passed, (\d+) tests failed out of (\d+)', text)
        if not m:
            failed += 1; failures.append('sanitizer build: ctest did not report')
        else:
            nf, total = int(m.group(2)), int(m.group(3))
            san_pass, san_fail = total - nf, nf
            passed += san_pass; failed += san_fail
            for line in text.splitlines():
                if re.search(r'\*\*\*(Failed|Exception)|Not Run', line):
                    failures.append('sanitizer: ' + line.strip())
arm_pass = arm_fail = 0
if arm_log:
    text = open(arm_log).read() if os.path.exists(arm_log) else ''
    m = re.search(r'(\d+)% tests passed, (\d+) tests failed out of (\d+)', text)
    if not m:
        failed += 1; failures.append('armhf build: ctest did not report (log: %s)' % arm_log)
    else:
        arm_fail, total = int(m.group(2)), int(m.group(3))
        arm_pass = total - arm_fail
        passed += arm_pass; failed += arm_fail
        for line in text.splitlines():
            if re.search(r'\*\*\*(Failed|Exception|Timeout)|Not Run', line):
                failures.append('armhf: ' + line.strip())
for f in failures:
    print('FAILED', f)
if ctest_log:
    print(f'sanitizer (ASan+UBSan) test binaries: {san_pass} passed, {san_fail} failed')
if arm_log:
    print(f'armhf (Cortex-A9, qemu-arm-static) test binaries: {arm_pass} passed, {arm_fail} failed')
print(f'tests: {passed} passed, {failed} failed, {skipped} skipped')
sys.exit(1 if failed or passed == 0 else 0)
PY
