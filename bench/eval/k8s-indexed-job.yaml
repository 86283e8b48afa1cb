# A dataset evaluated on many pods: a Kubernetes Indexed Job, one completion index per shard.
#
#   kubectl apply -f bench/eval/k8s-indexed-job.yaml      # edit image, flags and volume first
#   kubectl wait --for=condition=complete job/msreg-eval --timeout=24h
#   kubectl apply -f bench/eval/k8s-indexed-job.yaml -l step=merge   # or run the merge by hand:
#   msreg eval <the same flags> --out /results --merge /results/shard-*.jsonl
#
# Every pod runs `msreg eval ... --shard $JOB_COMPLETION_INDEX/8` and writes its own JSON
# lines to the shared volume; the merge gives the results, table and charts of an unsharded
# run, pair for pair. The image needs the `msreg` binary (`cargo install --path crates/cli`)
# and, for --descriptor msvconv, the models under $MSREG_MODELS (in the image, or a volume
# mounted at /models in both jobs).
apiVersion: batch/v1
kind: Job
metadata:
  name: msreg-eval
  labels: { step: shards }
spec:
  completionMode: Indexed
  completions: 8          # N: the number of shards
  parallelism: 8
  backoffLimit: 8
  template:
    spec:
      restartPolicy: OnFailure
      containers:
        - name: eval
          image: registry.example/msreg:latest
          env:
            - { name: SHARDS, value: "8" }
            - { name: MSREG_MODELS, value: /models }
          command: ["sh", "-c"]
          args:
            - >-
              msreg eval --dataset 3dmatch --root /data/3dmatch --descriptor fpfh
              --estimator teaser --quiet --out /results
              --shard "$JOB_COMPLETION_INDEX/$SHARDS"
              --json "/results/shard-$JOB_COMPLETION_INDEX.jsonl"
          resources: { requests: { cpu: "2", memory: 8Gi } }
          volumeMounts:
            - { name: data, mountPath: /data, readOnly: true }
            - { name: results, mountPath: /results }
      volumes:
        - { name: data, persistentVolumeClaim: { claimName: datasets } }
        - { name: results, persistentVolumeClaim: { claimName: msreg-results } }
---
apiVersion: batch/v1
kind: Job
metadata:
  name: msreg-eval-merge
  labels: { step: merge }
spec:
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: registry.example/msreg:latest
          # The same models as the shards: a run's key holds the model file's content.
          env:
            - { name: MSREG_MODELS, value: /models }
          command: ["sh", "-c"]
          args:
            - >-
              msreg eval --dataset 3dmatch --root /data/3dmatch --descriptor fpfh
              --estimator teaser --quiet --out /results --merge /results/shard-*.jsonl
          volumeMounts:
            - { name: data, mountPath: /data, readOnly: true }
            - { name: results, mountPath: /results }
      volumes:
        - { name: data, persistentVolumeClaim: { claimName: datasets } }
        - { name: results, persistentVolumeClaim: { claimName: msreg-results } }
