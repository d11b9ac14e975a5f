# mavtool report in GitHub Actions (docs/report-ci.md): evaluate the estimators on every change,
# publish report.html, show report.md in the job summary, fail the job on the gates.
# Copy to .github/workflows/mavtool-report.yml in the repository that holds report.yaml.
name: mavtool report

on:
  push:
    branches: [main]
  pull_request:
  workflow_dispatch:

permissions:
  contents: read
  checks: write          # the JUnit action publishes the gates as a check run

jobs:
  report:
    runs-on: ubuntu-24.04            # or [self-hosted, lab] next to the data and the Dask cluster
    timeout-minutes: 60
    env:
      MAVTOOL: "mavtool @ git+https://github.com/OWNER/mavtool@v0.1.0"   # pin the version you trust
      OPENBLAS_NUM_THREADS: "1"      # one thread per worker process
      DASK_SCHEDULER: ${{ vars.DASK_SCHEDULER }}   # e.g. tcp://dask.lab.example:8786; empty: local pool
    steps:
      - uses: actions/checkout@v4

      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"

      - name: Install mavtool
        run: python -m pip install "$MAVTOOL"

      - name: Cache of task results (a re-run recomputes only what changed)
        uses: actions/cache@v4
        with:
          path: .mavtool-cache
          key: mavtool-report-${{ github.sha }}
          restore-keys: mavtool-report-

      - name: Report (exit 1 when a gate fails)
        run: |
          sched=()
          if [ -n "$DASK_SCHEDULER" ]; then sched=(--scheduler "$DASK_SCHEDULER"); fi
          # the config by its absolute path: Dask workers resolve relative paths in their own folder
          mavtool report "$PWD/report.yaml" --out report --cache .mavtool-cache --quiet "${sched[@]}" \
            --fail-if 'vio-eval.S-MSCKF.V1_02.ate.trans.rmse > 0.3' \
            --fail-if 'vio-eval.S-MSCKF.V1_02.rpe.trans.mean > 0.05'

      - name: Job summary
        if: always()
        run: |
          if [ -f report/report.md ]; then
            cat report/report.md >> "$GITHUB_STEP_SUMMARY"
          else
            echo "mavtool report wrote no report.md: see the log of the Report step." >> "$GITHUB_STEP_SUMMARY"
          fi

      - name: Upload the report (report.html opens offline)
        if: always()
        uses: actions/upload-artifact@v4
        with:
          name: mavtool-report
          path: report/
          if-no-files-found: warn
          retention-days: 30

      - name: Gates as test results
        if: always()
        uses: mikepenz/action-junit-report@v5
        with:
          report_paths: report/junit.xml
          check_name: mavtool report gates
