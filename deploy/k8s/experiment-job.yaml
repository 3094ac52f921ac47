# The experiment grid as a Kubernetes Indexed Job on a shared volume, then the merge.
#
#   kubectl apply -f deploy/k8s/experiment-job.yaml           # plan, 14 shards, merge
#   kubectl logs -f job/fpl-experiment-merge                  # the table when it is done
#
# Every pod plans the folder (the same settings plan it once; other settings are refused), then
# computes the units whose index is its JOB_COMPLETION_INDEX modulo SHARDS. A pod that fails is
# retried by the Job and resumes: finished units and stages are kept, no unit is computed twice.
# The merge Job retries `fpl experiment merge` until every planned unit has its result.
# Adapt: the image (fpl built with scripts/setup.sh and `cargo build --release -p fpl-app`, with
# .cache/ beside it or FPL_CACHE_DIR pointing at MuJoCo and the MiniLM weights), the volume claim
# (ReadWriteMany: every pod writes into it), SETTINGS, and completions/parallelism = SHARDS.
# Size the requests from BENCHMARKS.md's per-unit cost table ("Experiment on a cluster").
# backoffLimitPerIndex needs Kubernetes 1.29 or later (on older clusters use backoffLimit).
# The volume must support file locks across nodes (flock): NFS mounted with locking, CephFS.
apiVersion: v1
kind: ConfigMap
metadata:
  name: fpl-experiment
data:
  OUT: /data/fpl-exp
  SHARDS: "14"
  SETTINGS: "--task all --seeds 3"
---
apiVersion: batch/v1
kind: Job
metadata:
  name: fpl-experiment
spec:
  completionMode: Indexed
  completions: 14
  parallelism: 14
  backoffLimitPerIndex: 3
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: shard
          image: registry.example.org/fpl:latest
          envFrom:
            - configMapRef:
                name: fpl-experiment
          env:
            - name: RAYON_NUM_THREADS
              value: "2"
          command: ["/bin/sh", "-c"]
          args:
            - >-
              fpl experiment plan $SETTINGS --out "$OUT" &&
              fpl experiment run-unit --out "$OUT" --shard "env/$SHARDS"
          resources:
            requests: { cpu: "2", memory: 1Gi }
            limits: { memory: 2Gi }
          volumeMounts:
            - { name: data, mountPath: /data }
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: fpl-experiment-data
---
apiVersion: batch/v1
kind: Job
metadata:
  name: fpl-experiment-merge
spec:
  backoffLimit: 2
  # Gives up after two days (a shard that keeps failing leaves its units missing).
  activeDeadlineSeconds: 172800
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: registry.example.org/fpl:latest
          envFrom:
            - configMapRef:
                name: fpl-experiment
          command: ["/bin/sh", "-c"]
          # Fails while units are missing (and names them); tries again every minute.
          args:
            - >-
              until [ -f "$OUT/plan.json" ] && fpl experiment merge --out "$OUT"; do sleep 60; done
          resources:
            requests: { cpu: "1", memory: 1Gi }
          volumeMounts:
            - { name: data, mountPath: /data }
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: fpl-experiment-data
