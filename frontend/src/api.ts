// Typed client for the lab's HTTP API. Types mirror the service's OpenAPI schema.

export interface Health {
  status: string;
  version: string;
  database: string;
  zenoh: Record<string, unknown>;
}

export interface PlantSummary {
  name: string;
  title: string;
  ts: number;
  gamma: number;
  trial_steps: number;
  state: { name: string; unit: string; low: number; high: number; wraps: boolean }[];
  action: { name: string; unit: string; low: number; high: number }[];
}

export class ApiError extends Error {
  constructor(
    readonly status: number,
    readonly detail: unknown,
  ) {
    super(`HTTP ${status}`);
  }
}

async function getJson<T>(path: string): Promise<T> {
  const response = await fetch(path, { headers: { Accept: "application/json" } });
  if (!response.ok) {
    throw new ApiError(response.status, await response.json().catch(() => null));
  }
  return (await response.json()) as T;
}

export const api = {
  health: () => getJson<Health>("/api/health"),
  plants: () => getJson<PlantSummary[]>("/api/plants"),
};
